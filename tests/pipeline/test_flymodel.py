"""The posed fly model carries its truth exactly (issue 3: 'Truth is exact')."""

import numpy as np
import pytest

from calibration import fit_similarity
from hullrec.angles import body_angles, stroke_plane_rotation, wing_angles
from pipeline.sim.flymodel import FlyModel, FlyState


@pytest.fixture(scope="module")
def model():
    return FlyModel(legs=True)


def _random_state(rng):
    return FlyState(
        position=rng.uniform(-3, 3, 3),
        yaw=rng.uniform(-np.pi, np.pi), pitch=rng.uniform(-1.4, 1.4),
        roll=rng.uniform(-np.pi, np.pi),
        left=(rng.uniform(-0.5, 3.0), rng.uniform(-0.5, 0.5), rng.uniform(0.2, 2.9)),
        right=(rng.uniform(-0.5, 3.0), rng.uniform(-0.5, 0.5), rng.uniform(0.2, 2.9)),
    )


def test_posed_model_gives_back_the_truth_angles(model, rng):
    body_local = np.concatenate([v for v, _ in model._body])
    n = len(model._wing[0]) // 2
    for _ in range(20):
        st = _random_state(rng)
        parts = model.pose(st)
        posed = np.concatenate(parts["body"].pieces)
        sim = fit_similarity(body_local, posed, with_scale=False)
        np.testing.assert_allclose(sim.t, st.position, atol=1e-9)
        yaw, pitch, roll = body_angles(sim.R)
        np.testing.assert_allclose(np.angle(np.exp(1j * (np.array([yaw, pitch, roll])
                                                         - [st.yaw, st.pitch, st.roll]))), 0,
                                   atol=1e-9)
        r_sp = stroke_plane_rotation(sim.R, model.morphology.beta)
        for side, truth in (("left", st.left), ("right", st.right)):
            v = parts[side].pieces[0]
            hinge, tip = v[0], v[n - 1]  # leading edge at r = 0 and r = R, where c(r) = 0
            span = (tip - hinge) / np.linalg.norm(tip - hinge)
            j = n // 2
            chord = (v[j] - v[n + j]) / np.linalg.norm(v[j] - v[n + j])  # trailing -> leading
            got = wing_angles(span, chord, r_sp, side)
            np.testing.assert_allclose(np.angle(np.exp(1j * (np.array(got) - truth))), 0,
                                       atol=1e-9)
            np.testing.assert_allclose(hinge, st.position + sim.R @ model.hinge_body(side),
                                       atol=1e-9)


def test_state_position_is_the_body_centroid(model):
    """Centroid of head + thorax + abdomen (no wings, pin, legs) is the body-frame origin."""
    step = 0.008
    axes = [np.arange(-1.4, 1.4, step), np.arange(-0.5, 0.5, step), np.arange(-0.5, 0.7, step)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    inside = model.inside_body(g)
    np.testing.assert_allclose(g[inside].mean(axis=0), 0, atol=0.002)  # mm
    length = np.ptp(g[inside][:, 0])
    assert length == pytest.approx(model.morphology.body_length_mm, abs=0.05)
    assert np.ptp(g[inside][:, 1]) == pytest.approx(model.morphology.thorax_width_mm, abs=0.03)


def test_wings_pin_and_hinges(model):
    m = model.morphology
    v = model._wing[0][:, :2]
    # planform area (shoelace of the outline: leading edge out, trailing edge back)
    n = len(v) // 2
    outline = np.concatenate([v[:n], v[n:][::-1]])
    x, y = outline[:, 0], outline[:, 1]
    area = 0.5 * abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1)))
    assert area == pytest.approx(m.wing_area_mm2, rel=0.01)
    assert m.wing_area_mm2 == pytest.approx(1.374, abs=0.001)
    assert np.ptp(v[:, 0]) == pytest.approx(m.wing_span_mm)
    # hinges sit at the dorsal thorax surface: the reference hinge offset (docs/reference.md)
    # puts them about 0.1 mm above the thorax ellipsoid (lowered to align the body's long axis
    # with x_b)
    for side in ("left", "right"):
        h = model.hinge_body(side)
        assert model.inside_body((0.8 * h)[None])[0]
    # the pin stands on the notum, in the sagittal plane, pointing dorsally
    tip = model.pin_tip_body
    assert abs(tip[1]) < 1e-12 and tip[2] > 1.5
    assert model.inside_body((model._pin_base - [0, 0, 0.05])[None])[0]


def test_body_long_axis_is_x_b():
    """x_b is the long principal axis of the body volume (what a reconstruction measures)."""
    step = 0.01
    x = np.arange(-1.5, 1.5, step)
    y, z = x[np.abs(x) <= 0.5], x[np.abs(x - 0.05) <= 0.65]  # the grid about the body only
    g = np.stack(np.meshgrid(x, y, z, indexing="ij"), -1).reshape(-1, 3)
    model = FlyModel()
    p = g[model.inside_body(g)]
    # no point of the body was left out: it keeps two steps clear of the grid's edges
    lo, hi = np.array([x[0], y[0], z[0]]), np.array([x[-1], y[-1], z[-1]])
    assert np.all(p.min(0) > lo + 2 * step) and np.all(p.max(0) < hi - 2 * step)
    assert np.linalg.norm(p.mean(0)) < 1e-3  # the state position is the body centroid
    q = p - p.mean(0)
    _, v = np.linalg.eigh(q.T @ q)
    assert np.degrees(np.arccos(abs(v[0, 2]))) < 0.05
