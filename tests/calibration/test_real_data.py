"""Real data: flydra's 5-camera calibration set (MIT, ../shared/data/flydra_sample_calibration)."""

import numpy as np
import pytest

from calibration import fit_dlt, project


def _plain_least_squares_dlt(x, uv):
    """The classic 11-parameter linear least-squares DLT (L12 = 1), as in Hedrick's tools."""
    n = len(x)
    a = np.zeros((2 * n, 11))
    a[0::2, 0:3], a[0::2, 3], a[0::2, 8:11] = x, 1, -uv[:, :1] * x
    a[1::2, 4:7], a[1::2, 7], a[1::2, 8:11] = x, 1, -uv[:, 1:2] * x
    return np.linalg.lstsq(a, uv.reshape(-1), rcond=None)[0]


@pytest.mark.parametrize("cam", [1, 2, 3, 4, 5])
def test_flydra_cameras_fit_at_least_as_well_as_plain_dlt(shared_data, cam):
    table = np.loadtxt(shared_data / "flydra_sample_calibration" / f"cam{cam}.points4cal.dat")
    x, uv = table[:, :3], table[:, 4:6]
    plain = project(_plain_least_squares_dlt(x, uv), x) - uv
    plain_rms = np.sqrt(np.mean(plain**2))
    fit = fit_dlt(x, uv)
    assert fit.n_points == len(x)
    assert fit.rms_px <= plain_rms + 1e-9
    assert 0.1 < fit.rms_px < 0.62  # the published range for this data set: 0.13-0.61 px
