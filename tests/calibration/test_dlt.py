import re

import numpy as np
import pytest

from calibration import (
    Calibration,
    CalibrationError,
    Camera,
    check_rig,
    decompose,
    dlt_from_matrix,
    dlt_from_pinhole,
    dlt_to_matrix,
    fit_dlt,
    project,
    read_calibration,
    triangulate,
    write_calibration,
)


def _volume_points(rng, n, half=5.0):
    return rng.uniform(-half, half, size=(n, 3))


def test_project_matches_matrix_form(rig, rng):
    x = _volume_points(rng, 20)
    for cam in rig.cameras:
        p = dlt_to_matrix(cam.dlt)
        xh = np.c_[x, np.ones(len(x))] @ p.T
        np.testing.assert_allclose(project(cam.dlt, x), xh[:, :2] / xh[:, 2:], rtol=1e-12)
    assert project(rig.dlt, x).shape == (3, 20, 2)


def test_fit_exact_data_recovers_coefficients(rig, rng):
    x = _volume_points(rng, 40)
    for cam in rig.cameras:
        uv = project(cam.dlt, x)
        fit = fit_dlt(x, uv)
        assert np.max(np.abs(fit.residuals)) < 1e-6
        np.testing.assert_allclose(fit.dlt, cam.dlt, rtol=1e-6, atol=1e-9)
        assert fit.n_points == 40


def test_fit_linear_only_is_exact_on_exact_data(rig, rng):
    x = _volume_points(rng, 12)
    uv = project(rig.cameras[0].dlt, x)
    fit = fit_dlt(x, uv, refine=False)
    assert fit.rms_px < 1e-6


def test_fit_ignores_unseen_points(rig, rng):
    x = _volume_points(rng, 30)
    uv = project(rig.cameras[1].dlt, x)
    uv[::3] = np.nan
    fit = fit_dlt(x, uv)
    assert fit.n_points == 20
    assert np.all(np.isnan(fit.residuals[::3]))
    assert fit.rms_px < 1e-6


def test_noisy_calibration_then_triangulation_error_is_as_expected(rig, rng):
    """0.3 px noise: the 3D error is what the noise implies, and no worse than true cameras."""
    noise = 0.3
    x_cal = _volume_points(rng, 300)
    fitted = np.stack([
        fit_dlt(x_cal, project(c.dlt, x_cal) + noise * rng.standard_normal((300, 2))).dlt
        for c in rig.cameras
    ])
    x = _volume_points(rng, 2000, half=4.0)
    uv = project(rig.dlt, x) + noise * rng.standard_normal((3, 2000, 2))
    ours = triangulate(fitted, uv)
    truth = triangulate(rig.dlt, uv)
    err = np.sqrt(np.mean(np.sum((ours.points - x) ** 2, axis=1)))
    err_true = np.sqrt(np.mean(np.sum((truth.points - x) ** 2, axis=1)))
    # each coordinate is seen by two of the three orthogonal cameras at ~0.04 mm/px:
    expected = np.sqrt(3) * noise * 0.04 / np.sqrt(2)
    assert err < 1.25 * expected
    assert err < 1.15 * err_true
    assert np.sqrt(np.mean(ours.residuals**2)) < noise * 1.1


def test_fit_errors():
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (10, 3))
    uv = rng.uniform(0, 500, (10, 2))
    with pytest.raises(CalibrationError, match="at least 6"):
        fit_dlt(x[:5], uv[:5])
    flat = x.copy()
    flat[:, 2] = 0.3
    with pytest.raises(CalibrationError, match="coplanar"):
        fit_dlt(flat, uv)
    bad = x.copy()
    bad[4] = np.nan
    with pytest.raises(CalibrationError, match=r"3D point\(s\) \[4\]"):
        fit_dlt(bad, uv)
    with pytest.raises(CalibrationError, match="shape"):
        fit_dlt(x, uv[:9])


def test_triangulate_exact_and_missing(rig, rng):
    x = _volume_points(rng, 50)
    uv = project(rig.dlt, x)
    uv[0, :10] = np.nan  # seen by two cameras only
    uv[1:, 10:15] = np.nan  # seen by one camera only
    tri = triangulate(rig.dlt, uv)
    ok = np.ones(50, bool)
    ok[10:15] = False
    np.testing.assert_allclose(tri.points[ok], x[ok], atol=1e-9)
    assert np.all(np.isnan(tri.points[10:15]))
    assert tri.n_cameras.tolist() == [2] * 10 + [1] * 5 + [3] * 35
    assert np.all(np.isnan(tri.residuals[0, :10]))
    assert np.nanmax(tri.residuals) < 1e-6
    # the linear solution alone is exact on exact data too
    lin = triangulate(rig.dlt, uv, refine=False)
    np.testing.assert_allclose(lin.points[ok], x[ok], atol=1e-8)


def test_triangulate_accepts_projection_matrices(rig, rng):
    x = _volume_points(rng, 5)
    uv = project(rig.dlt, x)
    tri = triangulate(dlt_to_matrix(rig.dlt) * 3.7, uv)
    np.testing.assert_allclose(tri.points, x, atol=1e-9)


def test_triangulate_refinement_reduces_pixel_error(rig, rng):
    x = _volume_points(rng, 500)
    uv = project(rig.dlt, x) + 0.5 * rng.standard_normal((3, 500, 2))
    lin = triangulate(rig.dlt, uv, refine=False)
    ref = triangulate(rig.dlt, uv)
    assert np.sum(ref.residuals**2) <= np.sum(lin.residuals**2)


def test_decompose_round_trip(rng):
    from scipy.spatial.transform import Rotation

    k = np.array([[6100.0, 1.5, 250.0], [0, 6050.0, 260.0], [0, 0, 1]])
    r = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    c = np.array([10.0, -240.0, 30.0])
    dlt = dlt_from_pinhole(k, r, c)
    cam = decompose(dlt)
    np.testing.assert_allclose(cam.K, k, rtol=1e-9)
    np.testing.assert_allclose(cam.R, r, atol=1e-12)
    np.testing.assert_allclose(cam.C, c, atol=1e-9)
    assert cam.fx == pytest.approx(6100.0) and cam.skew == pytest.approx(1.5)
    np.testing.assert_allclose(dlt_from_pinhole(cam.K, cam.R, cam.C), dlt, rtol=1e-10)
    # a point in front of the camera has positive depth
    assert cam.axis @ (np.zeros(3) - cam.C) > 0


def test_matrix_round_trip_and_degenerate_origin():
    p = np.arange(12.0).reshape(3, 4) + 1
    np.testing.assert_allclose(dlt_to_matrix(dlt_from_matrix(p)), p / p[2, 3])
    p[2, 3] = 0.0
    with pytest.raises(CalibrationError, match="focal plane"):
        dlt_from_matrix(p)


def _with(rig, k, dlt):
    cams = list(rig.cameras)
    cams[k] = Camera(cams[k].name, dlt, cams[k].width, cams[k].height)
    return Calibration(tuple(cams), up=rig.up)


def test_check_rig_accepts_real_rigs_and_mirrored_frames(rig):
    assert check_rig([c.dlt for c in rig.cameras], rig.names) == []
    # a left-handed calibration frame (x negated) flips every camera's depth alike: accepted
    flip = np.diag([-1.0, 1.0, 1.0, 1.0])
    mirrored = [dlt_from_matrix(dlt_to_matrix(c.dlt) @ flip) for c in rig.cameras]
    assert check_rig(mirrored, rig.names) == []


def test_check_rig_rejects_degenerate_and_reports_backward_cameras(rig, tmp_path, caplog):
    names = rig.names
    dlts = [c.dlt for c in rig.cameras]
    with pytest.raises(CalibrationError, match="camera 'xz': the DLT coefficients are all zero"):
        check_rig([dlts[0], np.zeros(11), dlts[2]], names)
    flat = dlt_to_matrix(dlts[1]).copy()
    flat[1] = 2 * flat[0]  # rows dependent: rank 2
    flat[2] = flat[0] + flat[1]
    flat = flat / flat[2, 3]
    with pytest.raises(CalibrationError, match="camera 'xz': degenerate DLT"):
        check_rig([dlts[0], dlt_from_matrix(flat), dlts[2]], names)
    # camera yz turned round on the spot (it looks away from the fly), or a view through a
    # mirror: the same projections, so a warning naming the camera, not an error
    p = decompose(dlts[2])
    turn = np.diag([-1.0, 1.0, -1.0])  # half turn about the camera's own y axis
    back = dlt_from_pinhole(p.K, turn @ p.R, p.C)
    (warning,) = check_rig([dlts[0], dlts[1], back], names)
    assert re.match(r"camera 'yz': the volume .* lies behind it", warning)
    mirror = dlt_from_matrix(dlt_to_matrix(dlts[2]) @ np.diag([-1.0, 1.0, 1.0, 1.0]))
    assert len(check_rig([dlts[0], dlts[1], mirror], names)) == 1
    # ... logged when a calibration file holding it is read
    write_calibration(tmp_path / "c.toml", _with(rig, 2, back))
    with caplog.at_level("WARNING", logger="calibration.io"):
        assert read_calibration(tmp_path / "c.toml").names == names
    assert "c.toml: camera 'yz': the volume" in caplog.text
    # the rank test does not depend on the length unit (mm to µm)
    scale = np.diag([1e-3, 1e-3, 1e-3, 1.0])
    assert check_rig([dlt_from_matrix(dlt_to_matrix(d) @ scale) for d in dlts], names) == []
