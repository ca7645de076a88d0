"""The quasi-steady model: coefficients, force directions, torque arm, reference sanity checks."""

import numpy as np
import pytest

from hullrec.morphology import Morphology
from pipeline.aero import body_axes_torque, force_coefficients, wing_load
from pipeline.sim.dynamics import WingStroke, cycle_mean_load

D = np.radians


def test_coefficients_match_reference():
    a = np.linspace(0, np.pi / 2, 9001)
    cl, _cd = force_coefficients(a)
    assert cl.max() == pytest.approx(1.805, abs=1e-3)
    assert np.degrees(a[np.argmax(cl)]) == pytest.approx(45.6, abs=0.1)
    _c0, d0 = force_coefficients(0.0)
    assert d0 == pytest.approx(0.393, abs=1e-3)
    assert force_coefficients(D(90))[1] == pytest.approx(3.461, abs=1e-3)


def test_force_directions_for_a_translating_plate():
    """Plate moving along -x, span along z, leading edge forward and up by 45°."""
    m = Morphology()
    span = np.array([0.0, 0.0, 1.0])
    chord = np.array([-np.cos(D(45)), np.sin(D(45)), 0.0])
    u = np.array([-2.0, 0.0, 0.0])
    load = wing_load(span, chord, np.zeros(3), u, m)
    q = 0.5 * m.air_density * m.wing_area_mm2 * 1e-6 * m.r2_squared * 4.0
    cl, cd = force_coefficients(D(45))
    assert np.degrees(load.alpha) == pytest.approx(45)
    np.testing.assert_allclose(load.force, [q * cd, q * cl, 0.0], rtol=1e-12)  # drag +x, lift +y
    # the same plate with leading and trailing edges swapped (alpha 135°): the lift direction
    # follows the chord (now -y) and C_L < 0 turns it back up: the same plate, lifted up
    back = wing_load(span, -chord, np.zeros(3), u, m)
    assert np.degrees(back.alpha) == pytest.approx(135)
    assert force_coefficients(D(135))[0] < 0
    assert back.force[1] == pytest.approx(-q * force_coefficients(D(135))[0])
    assert back.force[1] > 0
    # no velocity, no force
    assert np.all(wing_load(span, chord, np.zeros(3), np.zeros(3), m).force == 0)


def test_torque_arm_is_centre_of_pressure():
    m = Morphology()
    span = np.array([0.0, 1.0, 0.0])
    chord = np.array([1.0, 0.0, 0.0])
    hinge = np.array([0.0, 3e-4, 5e-4])
    load = wing_load(span, chord, hinge, np.array([0.0, 0.0, -1.0]), m)
    arm = hinge + 0.7 * 2.5e-3 * span + m.cop_chord_offset_mm * 1e-3 * chord
    np.testing.assert_allclose(load.torque, np.cross(arm, load.force), rtol=1e-12)


def test_body_axes_torque_signs():
    # a torque about +y (lab) pitches the nose down for an unrotated body
    tq = body_axes_torque(np.array([0.0, 1.0, 0.0]), np.eye(3))
    np.testing.assert_allclose(tq, [0.0, -1.0, 0.0])


def test_reference_sanity_checks():
    """docs/reference.md: at 45° pitch, mean lift ≈ 1.0 weight; ≈ -0.15 nN·m per degree of
    φ_front."""
    m = Morphology()
    s = WingStroke()
    weight = m.mass_mg * 1e-6 * m.gravity
    f, tq = cycle_mean_load(s, m, 45.0)
    assert f[2] / weight == pytest.approx(1.0, abs=0.05)
    _, tq1 = cycle_mean_load(s, m, 45.0, s.phi_front_deg + 1.0)
    assert (tq1[1] - tq[1]) * 1e9 == pytest.approx(-0.15, abs=0.02)
