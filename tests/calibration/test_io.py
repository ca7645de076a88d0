import numpy as np
import pandas as pd
import pytest

from calibration import (
    HEDRICK,
    OPENCV,
    Calibration,
    CalibrationError,
    PixelConvention,
    convert_points,
    project,
    read_calibration,
    read_dltdv_points,
    read_hedrick_csv,
    read_points_csv,
    write_calibration,
    write_hedrick_csv,
)
from calibration.model import Camera


def test_toml_round_trip_full_precision(rig, tmp_path):
    cams = tuple(Camera(c.name, c.dlt, c.width, c.height, {"rms_px": 0.123456789012345,
                                                          "n_points": 480})
                 for c in rig.cameras)
    calib = Calibration(cams, up=[0.1, 0.2, 0.97])
    path = tmp_path / "calibration.toml"
    write_calibration(path, calib, comment="test")
    back = read_calibration(path)
    assert back.names == calib.names
    np.testing.assert_array_equal(back.dlt, calib.dlt)  # bit for bit
    np.testing.assert_array_equal(back.up, calib.up)
    assert back.cameras[0].stats == {"rms_px": 0.123456789012345, "n_points": 480}
    assert (back.cameras[0].width, back.cameras[0].height) == (512, 512)
    text = path.read_text()
    assert 'format = "hullrec-calibration"' in text and "version = 1" in text


@pytest.mark.parametrize("conv", [PixelConvention("bottom-left", 1),
                                  PixelConvention("top-left", 1),
                                  PixelConvention("bottom-left", 0)])
def test_toml_other_conventions(rig, tmp_path, rng, conv):
    path = tmp_path / "c.toml"
    write_calibration(path, rig, convention=conv)
    text = path.read_text()
    assert f'pixel_origin = "{conv.origin}"' in text
    back = read_calibration(path)
    x = rng.uniform(-5, 5, (10, 3))
    np.testing.assert_allclose(project(back.dlt, x), project(rig.dlt, x), atol=1e-9)


def test_hedrick_csv_round_trip(rig, tmp_path, rng):
    path = tmp_path / "coefs.csv"
    write_hedrick_csv(path, rig)
    table = np.loadtxt(path, delimiter=",")
    assert table.shape == (11, 3)
    back = read_hedrick_csv(path, names=rig.names, image_size=(512, 512))
    x = rng.uniform(-5, 5, (10, 3))
    np.testing.assert_allclose(project(back.dlt, x), project(rig.dlt, x), atol=1e-9)
    # the file is in the bottom-left, first-pixel-1 convention
    uv_file = project(table[:, 0], x)
    np.testing.assert_allclose(uv_file, convert_points(project(rig.dlt[0], x), OPENCV, HEDRICK,
                                                       512), atol=1e-9)
    # same convention both ways: bit for bit
    path2 = tmp_path / "cv.csv"
    write_hedrick_csv(path2, rig, convention=OPENCV)
    np.testing.assert_array_equal(read_hedrick_csv(path2, convention=OPENCV).dlt, rig.dlt)
    assert read_hedrick_csv(path2, convention=OPENCV).names == ("cam1", "cam2", "cam3")


def test_hedrick_csv_errors(tmp_path, rig):
    path = tmp_path / "coefs.csv"
    write_hedrick_csv(path, rig)
    with pytest.raises(CalibrationError, match=r"3 camera column.*2 camera name"):
        read_hedrick_csv(path, names=["a", "b"], image_size=(512, 512))
    with pytest.raises(CalibrationError, match="height"):
        read_hedrick_csv(path)
    bad = tmp_path / "bad.csv"
    bad.write_text("1,2\n3,4\n")
    with pytest.raises(CalibrationError, match=r"bad.csv: expected 11 rows"):
        read_hedrick_csv(bad, convention=OPENCV)
    with pytest.raises(CalibrationError, match="not found"):
        read_hedrick_csv(tmp_path / "none.csv")


def test_read_calibration_errors(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("format = 'other'\n")
    with pytest.raises(CalibrationError, match=r"c.toml: format"):
        read_calibration(p)
    p.write_text("this is = = not toml")
    with pytest.raises(CalibrationError, match="not valid TOML"):
        read_calibration(p)
    p.write_text('format = "hullrec-calibration"\nversion = 1\n[[cameras]]\nname = "xy"\n'
                 "dlt = [1, 2, 3]\n")
    with pytest.raises(CalibrationError, match=r"camera 'xy'.*11 numbers"):
        read_calibration(p)
    with pytest.raises(CalibrationError, match="not found"):
        read_calibration(tmp_path / "missing.toml")


@pytest.mark.parametrize("style", ["pt", "dltdv8"])
def test_read_dltdv_points(tmp_path, rng, style):
    uv = rng.uniform(0, 500, (7, 2, 3, 2))
    uv[2, 1, 0] = np.nan
    cols = {}
    for p, pname in enumerate(["pt1", "pt2"] if style == "pt" else ["head", "tail"]):
        for c in range(3):
            for k, ax in enumerate(("X", "Y") if style == "pt" else ("U", "V")):
                cols[f"{pname}_cam{c + 1}_{ax}"] = uv[:, p, c, k]
    path = tmp_path / "pts.csv"
    pd.DataFrame(cols).to_csv(path, index=False)
    dp = read_dltdv_points(path)
    assert dp.n_cameras == 3 and len(dp.points) == 2
    np.testing.assert_array_equal(dp.uv, uv)
    with pytest.raises(CalibrationError, match=r"3 camera.*calibration has 2"):
        read_dltdv_points(path, n_cameras=2)


def test_read_dltdv_points_errors(tmp_path):
    path = tmp_path / "pts.csv"
    path.write_text("pt1_cam1_X,pt1_cam1_Y,frame\n1,2,3\n")
    with pytest.raises(CalibrationError, match=r"unknown column.*frame"):
        read_dltdv_points(path)
    path.write_text("pt1_cam1_X,pt1_cam2_Y\n1,2\n")
    with pytest.raises(CalibrationError, match="missing X or Y"):
        read_dltdv_points(path)


def test_read_points_csv(tmp_path, rig, rng):
    x = rng.uniform(-5, 5, (12, 3))
    uv = project(rig.dlt, x)
    conv = PixelConvention("bottom-left", 1)
    cols = {"x": x[:, 0], "y": x[:, 1], "z": x[:, 2]}
    for name, obs in zip(rig.names, uv, strict=True):
        obs = convert_points(obs, OPENCV, conv, 512)
        obs[0] = np.nan
        cols[f"{name}_u"], cols[f"{name}_v"] = obs[:, 0], obs[:, 1]
    path = tmp_path / "points.csv"
    pd.DataFrame(cols).to_csv(path, index=False)
    xyz, got = read_points_csv(path, convention=conv, heights=512)
    np.testing.assert_array_equal(xyz, x)
    assert list(got) == list(rig.names)
    np.testing.assert_allclose(got["xz"][1:], uv[1, 1:], atol=1e-9)
    assert np.all(np.isnan(got["xz"][0]))


def test_read_points_csv_errors(tmp_path):
    path = tmp_path / "points.csv"
    path.write_text("x,y,z,xy_u,xy_v,foo\n1,2,3,4,5,6\n")
    with pytest.raises(CalibrationError, match="unknown column 'foo'"):
        read_points_csv(path)
    path.write_text("x,y,z,xy_u,xy_v\n1,2,3,4,5\n,2,3,4,5\n")
    with pytest.raises(CalibrationError, match="NaN on line"):
        read_points_csv(path)
    path.write_text("a,b,c\n1,2,3\n")
    with pytest.raises(CalibrationError, match="first columns must be x, y, z"):
        read_points_csv(path)


def test_a_failed_write_names_the_users_file(tmp_path):
    from calibration.io import atomic_write_text

    (tmp_path / "plain").write_text("a file, not a folder")
    target = tmp_path / "plain" / "summary.json"
    with pytest.raises(OSError) as err:
        atomic_write_text(target, "{}")
    assert err.value.filename == str(target) and ".tmp" not in str(err.value)
    os_target = tmp_path / "out"
    os_target.mkdir()
    (os_target / "summary.json").mkdir()  # a folder where the file should go
    with pytest.raises(OSError) as err:
        atomic_write_text(os_target / "summary.json", "{}")
    assert err.value.filename == str(os_target / "summary.json")
    assert [p.name for p in os_target.iterdir()] == ["summary.json"]  # no temporary left
