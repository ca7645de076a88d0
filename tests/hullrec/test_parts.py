"""Parts and the wing fit: neighbourhoods of voxels, a rendered wing's rotation and span, what
is a pin."""

import numpy as np
import pytest

from calibration.synthetic import lab_rig
from hullrec.carve import Hull, projection_matrices
from hullrec.parts import _near, elongation, measure_parts
from hullrec.segment import estimate_background, fit_segmenter, segment
from hullrec.wingfit import fit_chords, fit_wing
from pipeline.sim.flymodel import FlyModel, FlyState
from pipeline.sim.render import Optics, Renderer


def test_near_equals_brute_force(rng):
    ref = rng.integers(20, 40, (400, 3))
    q = rng.integers(0, 60, (2000, 3))
    d = np.sqrt(((q[:, None, :] - ref[None]) ** 2).sum(-1)).min(1)
    for r in (1, 2, 3):
        np.testing.assert_array_equal(_near(q, ref, (60, 60, 60), r), d <= r)


def _rendered_wing(phi, eta, seed=1):
    """Silhouettes of a rendered fly, its cameras and its wings' (hinge, span, chord)."""
    rig = lab_rig(seed=4, size=(320, 320))
    model = FlyModel()
    ang = (np.radians(phi), 0.0, np.radians(eta))
    state = FlyState(np.zeros(3), 0.4, np.radians(45), 0.0, ang, ang)
    ren = Renderer(rig, Optics(), seed=seed)
    images = ren.render([model.pose(state)], noise=True)
    # background and levels from a few renders with the wings elsewhere
    others = [ren.render([model.pose(FlyState(np.zeros(3), 0.4, np.radians(45), 0.0,
                                              (np.radians(p), 0.0, 1.2),
                                              (np.radians(p), 0.0, 1.2)))])
              for p in (20, 60, 100, 140, 170)]
    full, dark = [], []
    for c in range(3):
        stack = np.stack([o[c] for o in others] + [images[c]])
        seg = fit_segmenter(stack, estimate_background(stack), open_px=7)
        s = segment(images[c], seg)
        full.append(s.full)
        dark.append(s.dark)
    return projection_matrices(rig.dlt), full, dark, model.wing_frames(state)


def _angle_deg(u, v):
    cos = abs(u @ v) / (np.linalg.norm(u) * np.linalg.norm(v))
    return np.degrees(np.arccos(min(cos, 1.0)))


@pytest.mark.parametrize("phi, eta", [(40, 37), (100, 143), (150, 120), (70, 60)])
def test_wing_rotation_from_silhouettes(phi, eta):
    p, full, dark, frames = _rendered_wing(phi, eta)
    hinge, s_vec, c_vec = frames["left"]
    other = frames["right"]
    found = fit_chords(p, full, dark, hinge, hinge + 2.5 * s_vec,
                       other=(other[0], other[0] + 2.5 * other[1]))
    best = found[0][0]
    assert _angle_deg(best, c_vec) < 4.0
    # the leading edge is told from the trailing edge (the planform sits behind its axis)
    assert best @ c_vec > 0


@pytest.mark.parametrize("phi, eta", [(40, 37), (100, 143)])
def test_wing_span_moves_back_onto_the_wing(phi, eta):
    p, full, dark, frames = _rendered_wing(phi, eta)
    hinge, s_vec, c_vec = frames["left"]
    other = frames["right"]
    n_vec = np.cross(s_vec, c_vec)
    for push in (0.12 * c_vec, -0.12 * n_vec, 0.08 * (n_vec - c_vec)):
        start = hinge + 2.5 * s_vec + push  # a tip off the wing, as a hull's can be
        tip, found = fit_wing(p, full, dark, hinge, start,
                              other=(other[0], other[0] + 2.5 * other[1]))
        span = (tip - hinge) / np.linalg.norm(tip - hinge)
        assert np.linalg.norm(tip - hinge) == pytest.approx(np.linalg.norm(start - hinge))
        assert np.linalg.norm(tip - start) <= 0.2 + 1e-9
        before = _angle_deg(start - hinge, s_vec)
        assert _angle_deg(span, s_vec) < 0.25 * before
        assert _angle_deg(found[0][0], c_vec) < 2.5
        assert abs(found[0][0] @ span) < 1e-9
    # with no shift allowed the span is the one given
    tip, found = fit_wing(p, full, dark, hinge, start, max_shift_mm=0.0)
    np.testing.assert_array_equal(tip, start)


def test_elongation_tells_a_rod_from_a_ball(rng):
    ball = rng.normal(0, 0.1, (500, 3))
    rod = np.column_stack([rng.uniform(0, 1.0, 500), rng.normal(0, 0.03, (500, 2))])
    assert elongation(ball) < 1.5
    assert elongation(rod) > 5


VOX = 0.02


def _voxel_body(y_half: int, z_low: int, span: float):
    """Grid indices ``(N, 3)`` and coordinates (0.02 mm voxels), an ellipsoid body and two
    flat wings reaching ``span`` mm from the midline."""
    g = np.mgrid[-60:61, -y_half:y_half + 1, z_low:61].reshape(3, -1).T
    x, y, z = (g * VOX).T
    body = (x / 1.0) ** 2 + (y / 0.35) ** 2 + (z / 0.35) ** 2 <= 1
    wing = (np.abs(z - 0.3) <= 0.02) & (np.abs(y) >= 0.5) & (np.abs(y) <= span) & \
        (np.abs(x - 0.1) <= 0.25)
    return g, (x, y, z), body, wing


def _hull(g, keep, dark, body) -> Hull:
    idx = g[keep] - g[keep].min(0)
    return Hull(points=g[keep] * VOX, index=idx.astype(np.int32), origin=np.zeros(3),
                voxel_mm=VOX, shape=tuple(int(v) for v in idx.max(0) + 1),
                dark=dark[keep], body=body[keep])


def _voxel_fly(pin_shape: str):
    """A voxel fly (0.02 mm grid): an ellipsoid body, two flat wings, and a dark piece off the
    body's back that is either a rod (a pin) or a ball (a head cut off at its neck)."""
    g, (x, y, z), body, wing = _voxel_body(75, -20, 1.4)
    if pin_shape == "rod":
        extra = (x ** 2 + y ** 2 <= 0.05 ** 2) & (z >= 0.45) & (z <= 1.2)
    else:
        extra = x ** 2 + y ** 2 + (z - 0.62) ** 2 <= 0.16 ** 2
    keep = body | wing | extra
    return _hull(g, keep, body | extra, body)


def test_only_a_rod_is_a_pin():
    """The dark group off the body gives the roll only when it is a rod; a compact one is
    no pin (and no wing either)."""
    rod = measure_parts(_voxel_fly("rod"))
    assert rod.pin_found
    np.testing.assert_allclose(rod.dorsal, [0, 0, 1], atol=0.02)
    ball = measure_parts(_voxel_fly("ball"))
    assert not ball.pin_found
    for w in (ball.a, ball.b):  # the ball joined neither wing
        assert np.isfinite(w.tip).all() and abs(w.tip[2] - 0.3) < 0.05


def test_a_given_body_frame_is_taken_as_it_is():
    """With the body frame given (a frame read again in the tracked one) its axis, sagittal
    normal and dorsal side are the parts', whatever the pin says, and the wings are split by
    its sagittal plane."""
    r = np.radians(20.0)
    frame = np.column_stack([[1.0, 0, 0], [0, np.cos(r), np.sin(r)], [0, -np.sin(r), np.cos(r)]])
    p = measure_parts(_voxel_fly("rod"), frame=frame)
    assert p.pin_found
    for got, want in zip((p.axis, p.sag_normal, p.dorsal), frame.T, strict=True):
        np.testing.assert_allclose(got, want, atol=1e-12)
    tips = sorted([p.a.tip, p.b.tip], key=lambda t: t[1])
    np.testing.assert_allclose([t[1] for t in tips], [-1.4, 1.4], atol=0.05)
    assert np.dot(p.a.tip - p.centroid, p.sag_normal) > 0  # a: the +normal side


@pytest.mark.parametrize("phi, eta, cam", [(40, 37, 0), (100, 143, 2)])
def test_a_wing_cut_by_an_image_border_still_fits(phi, eta, cam):
    """One camera's image ends half-way along the wing: beyond its border nothing is known,
    so the fit keeps the true rotation and nearly the score of the whole image (counted as
    "not fly", the hidden half would cost the true pose about 0.12)."""
    p, full, dark, frames = _rendered_wing(phi, eta)
    hinge, s_vec, c_vec = frames["left"]
    other = frames["right"]
    tip = hinge + 2.5 * s_vec
    h = p[cam] @ np.append(0.5 * (hinge + tip), 1.0)
    col = round(h[0] / h[2])  # the wing runs towards larger u in this camera: its tip is cut
    whole = fit_chords(p, full, dark, hinge, tip, other=(other[0], other[0] + 2.5 * other[1]))
    cut = fit_chords(p, [f[:, :col] if k == cam else f for k, f in enumerate(full)],
                     [f[:, :col] if k == cam else f for k, f in enumerate(dark)], hinge, tip,
                     other=(other[0], other[0] + 2.5 * other[1]))
    assert _angle_deg(cut[0][0], c_vec) < 2.0 and cut[0][0] @ c_vec > 0
    assert cut[0][1] >= whole[0][1] - 0.05


def test_a_wing_cut_in_two_keeps_its_tip_and_a_leg_is_left_out():
    """A wing whose outer fifth is cut off from the rest (a gap in the carving) keeps that
    piece, which holds its tip; a leg apart from the wing, nearer the body, is no wing."""
    g, (x, y, z), body, wing = _voxel_body(80, -40, 1.5)
    wing &= ~((y > 1.25) & (y < 1.31))           # the left wing's outer fifth apart
    leg = (np.abs(x - 0.2) <= 0.03) & (np.abs(y + 0.45) <= 0.03) & (z < -0.4) & (z > -0.75)
    keep = body | wing | leg
    hull = _hull(g, keep, body, body)
    p = measure_parts(hull, axis=np.array([1.0, 0, 0]))
    tips = sorted([p.a.tip, p.b.tip], key=lambda t: t[1])
    np.testing.assert_allclose(np.abs([t[1] for t in tips]), [1.5, 1.5], atol=0.05)
    for t in tips:  # the leg (below the body on the right) pulled no tip down
        assert abs(t[2] - 0.3) < 0.05
    right = p.a if p.a.tip[1] < 0 else p.b
    assert right.count == int(np.sum(wing & (y < 0)))  # every wing voxel, no leg voxel
