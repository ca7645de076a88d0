"""The self-check: a fly's fitted model projected back agrees with its silhouettes when the
pose is right, and measurably less when it is not."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calibration.synthetic import lab_rig
from hullrec.angles import body_rotation
from hullrec.carve import projection_matrices
from hullrec.segment import estimate_background, fit_segmenter, segment
from hullrec.selfcheck import body_template, frame_agreement, model_masks
from hullrec.wingfit import Planform
from pipeline.sim.flymodel import FlyModel, FlyState
from pipeline.sim.render import Optics, Renderer

WING = (np.radians(70), 0.1, np.radians(60))


@pytest.fixture(scope="module")
def scene():
    rig = lab_rig(seed=4, size=(320, 320))
    model = FlyModel()
    ren = Renderer(rig, Optics(), seed=3)
    state = FlyState(np.zeros(3), 0.4, np.radians(45), 0.2, WING, WING)
    images = ren.render([model.pose(state)])
    others = [ren.render([model.pose(FlyState(np.full(3, 0.3 * k), 0.4, np.radians(45), 0.2,
                                              (np.radians(p), 0.0, 1.2),
                                              (np.radians(p), 0.0, 1.2)))])
              for k, p in enumerate((20, 60, 100, 140, 170))]
    sil = []
    for c in range(3):
        stack = np.stack([o[c] for o in others] + [images[c]])
        seg = fit_segmenter(stack, estimate_background(stack), open_px=7)
        sil.append(segment(images[c], seg, roi=(60, 260, 60, 260)))
    # the body's voxels on a 50 µm grid, in body coordinates
    ax = np.arange(-1.5, 1.5, 0.05)
    g = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1).reshape(-1, 3)
    body = g[model.inside_body(g)]
    return projection_matrices(rig.dlt), model, state, sil, body


def _score(scene, rotation=None, wing=WING):
    p, model, state, sil, body = scene
    rot = state.rotation if rotation is None else rotation
    masks = model_masks(p, [s.roi for s in sil], position=np.zeros(3), rotation=rot,
                        template=body, voxel_mm=0.05, wings={"left": wing, "right": wing},
                        hinges={s: model.hinge_body(s) for s in ("left", "right")},
                        spans={"left": 2.5, "right": 2.5}, beta=np.radians(45),
                        planform=Planform())
    return frame_agreement(sil, masks)


def test_the_true_pose_agrees(scene):
    assert np.all(_score(scene) > 0.85)


def test_a_wrong_pose_agrees_less(scene):
    good = _score(scene).min()
    _, _, state, _, _ = scene
    rolled = body_rotation(state.yaw, state.pitch, state.roll + np.radians(40))
    assert _score(scene, rotation=rolled).min() < good - 0.1
    swung = (WING[0] + np.radians(35), WING[1], WING[2])
    assert _score(scene, wing=swung).min() < good - 0.1
    # a wing left out leaves its pixels unexplained
    missing = (np.nan, np.nan, np.nan)
    p, model, st, sil, body = scene
    masks = model_masks(p, [s.roi for s in sil], position=np.zeros(3), rotation=st.rotation,
                        template=body, voxel_mm=0.05, wings={"left": WING, "right": missing},
                        hinges={s: model.hinge_body(s) for s in ("left", "right")},
                        spans={"left": 2.5, "right": 2.5}, beta=np.radians(45),
                        planform=Planform())
    assert frame_agreement(sil, masks).min() < good - 0.05


def test_body_template_is_where_the_samples_agree(rng):
    body = np.stack(np.meshgrid(*[np.arange(-5, 6)] * 3, indexing="ij"), -1).reshape(-1, 3)
    body = body[np.sum((body / [5, 2, 2]) ** 2, 1) <= 1] * 0.05
    pts, cents, rots = [], [], []
    for k in range(6):
        r = Rotation.random(random_state=k).as_matrix()
        c = rng.normal(0, 1, 3)
        extra = rng.normal(0, 1, (5, 3))  # a few stray voxels in one frame each
        pts.append(np.concatenate([body, extra]) @ r.T + c)
        cents.append(c)
        rots.append(r)
    t = body_template(pts, np.array(cents), np.array(rots), 0.05)
    assert {tuple(v) for v in np.rint(t / 0.05).astype(int)} == \
        {tuple(v) for v in np.rint(body / 0.05).astype(int)}
    assert len(body_template([], np.empty((0, 3)), np.empty((0, 3, 3)), 0.05)) == 0


def test_a_kept_view_compares_as_its_silhouettes(rng):
    """The compact view kept from the per-frame pass gives the same masks as the
    silhouettes it was made from (window, full mask, pin pixels)."""
    from hullrec.segment import Silhouettes
    from hullrec.selfcheck import FlyView, compared_masks

    full = np.zeros((60, 80), np.uint8)
    full[12:47, 9:71] = rng.integers(0, 2, (35, 62))
    pin = np.array([[20.0, 15.0], [21.0, 16.0], [75.0, 2.0]])  # the last one off the window
    sil = Silhouettes(full, full, full, roi=(10, 50, 5, 75), pin=pin)
    mask = rng.integers(0, 2, (40, 70)).astype(np.uint8)
    view = FlyView.of(sil)
    assert view.roi == sil.roi
    for a, b in zip(compared_masks(view, mask), compared_masks(sil, mask), strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(KeyError):
        view.crop("dark")
