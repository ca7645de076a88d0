"""Parts and the wing fit: neighbourhoods of voxels, and a rendered wing's rotation."""

import numpy as np
import pytest

from calibration.synthetic import lab_rig
from hullrec.carve import projection_matrices
from hullrec.parts import _near
from hullrec.segment import estimate_background, fit_segmenter, segment
from hullrec.wingfit import fit_chords
from pipeline.sim.flymodel import FlyModel, FlyState
from pipeline.sim.render import Optics, Renderer


def test_near_equals_brute_force(rng):
    ref = rng.integers(20, 40, (400, 3))
    q = rng.integers(0, 60, (2000, 3))
    d = np.sqrt(((q[:, None, :] - ref[None]) ** 2).sum(-1)).min(1)
    for r in (1, 2, 3):
        np.testing.assert_array_equal(_near(q, ref, (60, 60, 60), r), d <= r)


@pytest.mark.parametrize("phi, eta", [(40, 37), (100, 143), (150, 120), (70, 60)])
def test_wing_rotation_from_silhouettes(phi, eta):
    rig = lab_rig(seed=4, size=(320, 320))
    model = FlyModel()
    ang = (np.radians(phi), 0.0, np.radians(eta))
    state = FlyState(np.zeros(3), 0.4, np.radians(45), 0.0, ang, ang)
    ren = Renderer(rig, Optics(), seed=1)
    images = ren.render([model.pose(state)], noise=True)
    # background and levels from a few renders with the wings elsewhere
    others = [ren.render([model.pose(FlyState(np.zeros(3), 0.4, np.radians(45), 0.0,
                                              (np.radians(p), 0.0, 1.2),
                                              (np.radians(p), 0.0, 1.2)))])
              for p in (20, 60, 100, 140, 170)]
    p = projection_matrices(rig.dlt)
    full, dark = [], []
    for c in range(3):
        stack = np.stack([o[c] for o in others] + [images[c]])
        seg = fit_segmenter(stack, estimate_background(stack), open_px=7)
        s = segment(images[c], seg)
        full.append(s.full)
        dark.append(s.dark)
    frames = model.wing_frames(state)
    hinge, s_vec, c_vec = frames["left"]
    other = frames["right"]
    found = fit_chords(p, full, dark, hinge, hinge + 2.5 * s_vec,
                       other=(other[0], other[0] + 2.5 * other[1]))
    best = found[0][0]
    err = np.degrees(np.arccos(min(1.0, abs(best @ c_vec))))
    assert err < 4.0
    # the leading edge is told from the trailing edge (the planform sits behind its axis)
    assert best @ c_vec > 0
