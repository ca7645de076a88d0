import numpy as np
import pytest

from calibration import CalibrationError, calibrate_wand, fit_similarity, project, triangulate
from calibration.synthetic import simulate_wand


@pytest.fixture(scope="module")
def wand_case(rig):
    """200 frames of a 19.5 mm wand, 0.3 px noise, 10 % missing, 5 gross outliers."""
    rng = np.random.default_rng(195)
    rec = simulate_wand(rig, rng, n_frames=200, length=19.5, noise_px=0.3, missing=0.1,
                        n_outliers=5)
    result = calibrate_wand(rec.uv, 19.5, image_sizes=[(512, 512)] * 3, focal_px=1.2 * 6000,
                            names=rig.names)
    return rec, result


def test_wand_reprojection_and_length(wand_case):
    _rec, res = wand_case
    for cam in res.calibration.cameras:
        assert cam.stats["rms_px"] <= 0.5
        assert cam.stats["n_points"] > 200
    lengths = res.wand_lengths[np.isfinite(res.wand_lengths)]
    assert len(lengths) > 80
    assert abs(np.mean(lengths) - 19.5) / 19.5 <= 0.002
    assert res.wand_score < 1.0


def test_wand_points_match_truth_after_alignment(wand_case, rig):
    rec, res = wand_case
    est, true = res.wand_points.reshape(-1, 3), rec.points.reshape(-1, 3)
    sim = fit_similarity(est, true, with_scale=False)
    err = np.linalg.norm(sim.apply(est) - true, axis=1)
    ok = np.isfinite(err)
    rms = np.sqrt(np.mean(err[ok] ** 2))
    assert rms <= 0.020  # mm
    # as good as triangulating the same observations with the true cameras
    uv = rec.uv.reshape(-1, 3, 2).copy()
    uv[res.wand_outliers.reshape(-1, 3)] = np.nan
    ref = triangulate(rig.dlt, uv.transpose(1, 0, 2)).points
    ref_err = np.linalg.norm(ref - true, axis=1)
    both = ok & np.isfinite(ref_err)
    assert rms <= 1.1 * np.sqrt(np.mean(ref_err[both] ** 2))


def test_wand_cameras_project_like_truth(wand_case, rig):
    rec, res = wand_case
    est, true = res.wand_points.reshape(-1, 3), rec.points.reshape(-1, 3)
    sim = fit_similarity(true, est, with_scale=False)  # truth frame -> calibration frame
    x = np.random.default_rng(1).uniform(-4, 4, (200, 3))
    d = project(res.calibration.dlt, sim.apply(x)) - project(rig.dlt, x)
    assert np.sqrt(np.mean(d**2)) < 0.5  # px, over the whole fly volume


def test_wand_outliers_flagged(wand_case):
    rec, res = wand_case
    usable = (np.isfinite(rec.uv[..., 0]).sum(axis=2) >= 2)[..., None]
    detectable = rec.outliers & usable
    assert detectable.sum() >= 3
    # each gross error is flagged, or (seen by two cameras only, where either observation may
    # be the wrong one) its point is left out; none is silently used
    dropped = np.isnan(res.wand_points[..., 0])[..., None] & detectable
    assert np.all(res.wand_outliers[detectable] | dropped[detectable])
    assert res.wand_outliers[detectable].sum() >= detectable.sum() - 1
    false_alarms = (res.wand_outliers & ~rec.outliers).sum()
    assert false_alarms <= 0.02 * np.isfinite(rec.uv[..., 0]).sum()


def test_wand_seen_by_one_camera_only(rig):
    rng = np.random.default_rng(3)
    rec = simulate_wand(rig, rng, n_frames=50)
    uv = rec.uv.copy()
    uv[:, :, 1:] = np.nan
    with pytest.raises(CalibrationError, match="two or more cameras"):
        calibrate_wand(uv, 19.5, image_sizes=[(512, 512)] * 3)


def test_wand_bad_shapes():
    with pytest.raises(CalibrationError, match="shape"):
        calibrate_wand(np.zeros((5, 3, 2, 2)), 19.5, image_sizes=[(512, 512)] * 2)
    with pytest.raises(CalibrationError, match="positive"):
        calibrate_wand(np.zeros((5, 2, 2, 2)), -1.0, image_sizes=[(512, 512)] * 2)
    with pytest.raises(CalibrationError, match="image sizes"):
        calibrate_wand(np.zeros((5, 2, 2, 2)), 19.5, image_sizes=[(512, 512)])


@pytest.mark.slow
def test_wand_with_unpaired_points_and_principal_point(rig):
    rng = np.random.default_rng(11)
    rec = simulate_wand(rig, rng, n_frames=120, n_outliers=0)
    background = rng.uniform(-6, 6, (40, 3))
    unpaired = project(rig.dlt, background).transpose(1, 0, 2)
    unpaired = unpaired + 0.3 * rng.standard_normal(unpaired.shape)
    res = calibrate_wand(rec.uv, 19.5, image_sizes=[(512, 512)] * 3, focal_px=6000.0,
                         unpaired_uv=unpaired, fit_principal_point=True)
    assert res.unpaired_points.shape == (40, 3)
    sim = fit_similarity(res.wand_points.reshape(-1, 3), rec.points.reshape(-1, 3),
                         with_scale=False)
    err = np.linalg.norm(sim.apply(res.unpaired_points) - background, axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.020
    assert all(c.stats["rms_px"] < 0.5 for c in res.calibration.cameras)
