import itertools

import numpy as np
import pytest

from calibration import (
    OPENCV,
    CalibrationError,
    PixelConvention,
    convert_dlt,
    convert_points,
    project,
)

ALL = [PixelConvention(o, f) for o in ("top-left", "bottom-left") for f in (0, 1)]
H = 480


def test_table_of_conventions():
    """docs/conventions.md: u, v of the OpenCV pixel (col, row) = (3, 5) in an image of height H."""
    col_row = np.array([[3.0, 5.0]])
    expected = {
        ("top-left", 0): (3, 5),
        ("top-left", 1): (4, 6),
        ("bottom-left", 1): (4, H - 5),
        ("bottom-left", 0): (3, H - 1 - 5),
    }
    for conv in ALL:
        out = convert_points(col_row, OPENCV, conv, H)
        assert tuple(out[0]) == expected[(conv.origin, conv.first_pixel)]


@pytest.mark.parametrize(("src", "dst"), list(itertools.product(ALL, ALL)))
def test_points_and_coefficients_round_trip(src, dst, rig, rng):
    x = rng.uniform(-5, 5, (30, 3))
    dlt_cv = rig.cameras[0].dlt
    dlt_src = convert_dlt(dlt_cv, OPENCV, src, H)
    uv_src = project(dlt_src, x)
    # points and coefficients convert consistently
    dlt_dst = convert_dlt(dlt_src, src, dst, H)
    np.testing.assert_allclose(project(dlt_dst, x), convert_points(uv_src, src, dst, H),
                               atol=1e-9)
    # and back
    np.testing.assert_allclose(convert_dlt(dlt_dst, dst, src, H), dlt_src, rtol=1e-12,
                               atol=1e-12)
    np.testing.assert_allclose(convert_points(convert_points(uv_src, src, dst, H), dst, src, H),
                               uv_src, atol=1e-12)


def test_nan_and_errors():
    uv = np.array([[np.nan, 1.0]])
    assert np.isnan(convert_points(uv, OPENCV, PixelConvention("top-left", 1))[0, 0])
    with pytest.raises(CalibrationError, match="height"):
        convert_points(uv, OPENCV, PixelConvention("bottom-left", 1))
    with pytest.raises(CalibrationError, match="pixel_origin"):
        PixelConvention("centre", 0)
    with pytest.raises(CalibrationError, match="first_pixel"):
        PixelConvention("top-left", 2)
