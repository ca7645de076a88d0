import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calibration import (
    Calibration,
    CalibrationError,
    Similarity,
    align_from_axis_points,
    fit_similarity,
    project,
    rotation_to_up,
    to_z_up,
    transform_calibration,
)


def test_rotation_to_up(rng):
    for up in [rng.normal(size=3) for _ in range(5)] + [[0, 0, 1.0], [0, 0, -2.0], [1, 0, 0]]:
        r = rotation_to_up(up)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0)
        np.testing.assert_allclose(r @ (np.asarray(up) / np.linalg.norm(up)), [0, 0, 1],
                                   atol=1e-12)
        # smallest rotation: the axis up × z is left unchanged
        axis = np.cross(up, [0, 0, 1])
        if np.linalg.norm(axis) > 1e-9:
            np.testing.assert_allclose(r @ axis, axis, atol=1e-12)
    np.testing.assert_array_equal(rotation_to_up([0, 0, 3]), np.eye(3))
    with pytest.raises(CalibrationError):
        rotation_to_up([0, 0, 0])


def test_transform_calibration_is_exact(rig, rng):
    x = rng.uniform(-5, 5, (40, 3))
    sim = Similarity(R=Rotation.from_rotvec(rng.normal(size=3)).as_matrix(),
                     t=np.array([3.0, -2.0, 10.0]), scale=1.7)
    moved = transform_calibration(rig, sim)
    np.testing.assert_allclose(project(moved.dlt, sim.apply(x)), project(rig.dlt, x), atol=1e-9)
    np.testing.assert_allclose(moved.up, sim.R @ rig.up)
    back = transform_calibration(moved, sim.inverse())
    np.testing.assert_allclose(back.dlt, rig.dlt, rtol=1e-9, atol=1e-12)


def test_to_z_up(rig, rng):
    up = np.array([0.3, -0.2, 0.9])
    tilted = Calibration(rig.cameras, up=up)
    level, r = to_z_up(tilted)
    np.testing.assert_allclose(level.up, [0, 0, 1], atol=1e-12)
    x = rng.uniform(-5, 5, (10, 3))
    np.testing.assert_allclose(project(level.dlt, x @ r.T), project(rig.dlt, x), atol=1e-9)


def test_align_from_axis_points(rng):
    true = Similarity(R=Rotation.from_rotvec(rng.normal(size=3)).as_matrix(),
                      t=rng.normal(size=3))
    inv = true.inverse()  # axis frame -> current frame
    o, px, py, pz = inv.apply(np.array([[0, 0, 0], [5.0, 0, 0], [0, 7.0, 0], [0, 0, 3.0]]))
    for kwargs in ({"x": px, "y": py}, {"x": px, "y": py, "z": pz}, {"x": px, "z": pz},
                   {"y": py, "z": pz}):
        sim = align_from_axis_points(o, **kwargs)
        np.testing.assert_allclose(sim.R, true.R, atol=1e-12)
        np.testing.assert_allclose(sim.t, true.t, atol=1e-12)
    only_z = align_from_axis_points(o, z=pz)
    np.testing.assert_allclose(only_z.apply(pz), [0, 0, 3.0], atol=1e-12)
    with pytest.raises(CalibrationError, match="only when it is \\+z"):
        align_from_axis_points(o, x=px)
    with pytest.raises(CalibrationError, match="collinear"):
        align_from_axis_points(o, x=px, y=o + 2 * (px - o))


def test_fit_similarity(rng):
    a = rng.normal(size=(20, 3))
    true = Similarity(R=Rotation.from_rotvec(rng.normal(size=3)).as_matrix(),
                      t=rng.normal(size=3), scale=2.5)
    b = true.apply(a)
    b[3] = np.nan
    sim = fit_similarity(a, b)
    np.testing.assert_allclose(sim.R, true.R, atol=1e-12)
    assert sim.scale == pytest.approx(2.5)
    rigid = fit_similarity(a, Similarity(R=true.R, t=true.t).apply(a), with_scale=False)
    assert rigid.scale == 1.0
    np.testing.assert_allclose(rigid.R, true.R, atol=1e-12)
    np.testing.assert_allclose(rigid.t, true.t, atol=1e-12)
