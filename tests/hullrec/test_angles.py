"""The angle definitions of docs/conventions.md: forward formulas, inverse, special cases."""

import numpy as np
import pytest

from hullrec.angles import (
    body_angles,
    body_rotation,
    cross,
    rot_x,
    rot_y,
    rot_z,
    stroke_plane_rotation,
    wing_angles,
    wing_vectors,
)

D = np.radians


def _wrap(a):
    return np.angle(np.exp(1j * a))


def test_elementary_rotations_are_right_handed():
    np.testing.assert_allclose(rot_z(D(90)) @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(rot_x(D(90)) @ [0, 1, 0], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(rot_y(D(90)) @ [0, 0, 1], [1, 0, 0], atol=1e-15)


def test_body_angle_definitions():
    r = body_rotation(D(30), D(50), D(0))
    xb = r[:, 0]
    assert np.degrees(np.arcsin(xb[2])) == pytest.approx(50)  # pitch = asin(x_b · z), nose up
    assert np.degrees(np.arctan2(xb[1], xb[0])) == pytest.approx(30)
    # roll > 0 lifts the left side (y_b points left)
    assert body_rotation(0, 0, D(10))[2, 1] > 0
    # columns are x_b, y_b, z_b = x_b × y_b
    np.testing.assert_allclose(np.cross(r[:, 0], r[:, 1]), r[:, 2], atol=1e-15)


def test_body_round_trip(rng):
    yaw, pitch, roll = rng.uniform(-3.1, 3.1, 200), rng.uniform(-1.5, 1.5, 200), \
        rng.uniform(-3.1, 3.1, 200)
    y, p, r = body_angles(body_rotation(yaw, pitch, roll))
    assert np.max(np.abs(_wrap(y - yaw))) < 1e-12
    assert np.max(np.abs(p - pitch)) < 1e-12
    assert np.max(np.abs(_wrap(r - roll))) < 1e-12


def test_stroke_plane_is_horizontal_at_45_pitch():
    sp = stroke_plane_rotation(body_rotation(0, D(45), 0), D(45))
    np.testing.assert_allclose(sp, np.eye(3), atol=1e-15)


def test_wing_special_angles():
    sp = np.eye(3)  # f = x, y_b = y, n = z
    s, c = wing_vectors(0, 0, D(90), sp, "left")
    np.testing.assert_allclose(s, [1, 0, 0], atol=1e-15)  # φ = 0: span forward
    np.testing.assert_allclose(c, [0, 0, 1], atol=1e-15)  # η = 90: leading edge dorsal
    s, _ = wing_vectors(D(90), 0, 0, sp, "left")
    np.testing.assert_allclose(s, [0, 1, 0], atol=1e-15)  # φ = 90: sideways (left)
    s, _ = wing_vectors(D(90), 0, 0, sp, "right")
    np.testing.assert_allclose(s, [0, -1, 0], atol=1e-15)  # the right wing mirrors
    s, _ = wing_vectors(D(180), 0, 0, sp, "left")
    np.testing.assert_allclose(s, [-1, 0, 0], atol=1e-15)  # φ = 180: backward
    s, _ = wing_vectors(0, D(30), 0, sp, "left")
    assert s[2] == pytest.approx(0.5)  # deviation: dorsal elevation
    # η = 0: leading edge forward, i.e. along -e_t (against increasing φ)
    _, c = wing_vectors(D(90), 0, 0, sp, "left")
    np.testing.assert_allclose(c, [1, 0, 0], atol=1e-15)


@pytest.mark.parametrize("side", ["left", "right"])
def test_wing_round_trip(rng, side):
    n = 300
    sp = stroke_plane_rotation(body_rotation(rng.uniform(-3, 3, n), rng.uniform(-1.4, 1.4, n),
                                             rng.uniform(-3, 3, n)), D(45))
    phi, th, eta = rng.uniform(-3.1, 3.1, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-3.1, 3.1, n)
    s, c = wing_vectors(phi, th, eta, sp, side)
    assert np.max(np.abs(np.sum(s * c, axis=1))) < 1e-14
    p2, t2, e2 = wing_angles(s, c, sp, side)
    assert np.max(np.abs(_wrap(p2 - phi))) < 1e-12
    assert np.max(np.abs(t2 - th)) < 1e-12
    assert np.max(np.abs(_wrap(e2 - eta))) < 1e-12


def test_symmetric_stroke_reports_same_numbers():
    sp = stroke_plane_rotation(body_rotation(D(40), D(50), D(0)), D(45))
    sl, cl = wing_vectors(D(60), D(10), D(40), sp, "left")
    sr, cr = wing_vectors(D(60), D(10), D(40), sp, "right")
    # mirror images through the sagittal plane (x_b, z_b)
    yb = body_rotation(D(40), D(50), D(0))[:, 1]
    np.testing.assert_allclose(sr, sl - 2 * (sl @ yb) * yb, atol=1e-15)
    np.testing.assert_allclose(wing_angles(sr, cr, sp, "right"), wing_angles(sl, cl, sp, "left"),
                               atol=1e-12)


def test_cross_is_numpys_to_the_bit(rng):
    a, b = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    np.testing.assert_array_equal(cross(a, b), np.cross(a, b))
    np.testing.assert_array_equal(cross(a[0], b), np.cross(a[0], b))  # broadcast
    np.testing.assert_array_equal(cross(a[0], [1.0, 0, 0]), np.cross(a[0], [1.0, 0, 0]))
