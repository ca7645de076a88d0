"""``hullrec calibrate``: the commands, their outputs and their one-line errors."""

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from calibration import (
    HEDRICK,
    OPENCV,
    convert_points,
    project,
    read_calibration,
    write_hedrick_csv,
)
from calibration.synthetic import simulate_wand
from pipeline.cli import cli


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def assert_one_line_error(result, *fragments):
    assert result.exit_code == 1, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    lines = [line for line in result.output.strip().splitlines() if line]
    assert len(lines) == 1 and lines[0].startswith("Error: "), result.output
    for frag in fragments:
        assert frag in lines[0], lines[0]


def _points_csv(path, rig, rng, n=40, conv=OPENCV):
    x = rng.uniform(-5, 5, (n, 3))
    cols = {"x": x[:, 0], "y": x[:, 1], "z": x[:, 2]}
    for name, uv in zip(rig.names, project(rig.dlt, x), strict=True):
        uv = convert_points(uv + 0.1 * rng.standard_normal(uv.shape), OPENCV, conv, 512)
        cols[f"{name}_u"], cols[f"{name}_v"] = uv[:, 0], uv[:, 1]
    pd.DataFrame(cols).to_csv(path, index=False)
    return x


def test_calibrate_points(tmp_path, rig, rng):
    src = tmp_path / "points.csv"
    _points_csv(src, rig, rng, conv=HEDRICK)
    out = tmp_path / "calibration.toml"
    result = run("calibrate", "points", src, "-o", out, "--pixel-origin", "bottom-left",
                 "--first-pixel", "1", "--image-size", "512x512")
    assert result.exit_code == 0, result.output
    assert "rms_px" in result.output and "xy" in result.output
    calib = read_calibration(out)
    assert calib.names == rig.names
    x = rng.uniform(-4, 4, (20, 3))
    assert np.max(np.abs(project(calib.dlt, x) - project(rig.dlt, x))) < 0.2
    assert all(c.stats["rms_px"] < 0.2 for c in calib.cameras)


def test_calibrate_points_bad_input(tmp_path, rig, rng):
    src = tmp_path / "points.csv"
    _points_csv(src, rig, rng, n=5)
    assert_one_line_error(run("calibrate", "points", src, "-o", tmp_path / "c.toml"),
                          "points.csv", "at least 6")
    # coplanar object
    _points_csv(src, rig, rng, n=20)
    df = pd.read_csv(src)
    df["z"] = 1.0
    df.to_csv(src, index=False)
    assert_one_line_error(run("calibrate", "points", src, "-o", tmp_path / "c.toml"),
                          "coplanar")
    # a row with NaN coordinates
    _points_csv(src, rig, rng, n=20)
    df = pd.read_csv(src)
    df.loc[3, "y"] = np.nan
    df.to_csv(src, index=False)
    assert_one_line_error(run("calibrate", "points", src, "-o", tmp_path / "c.toml"),
                          "line(s) 5")
    # an unknown column
    df = pd.read_csv(src).assign(temperature=20.0)
    df.to_csv(src, index=False)
    assert_one_line_error(run("calibrate", "points", src, "-o", tmp_path / "c.toml"),
                          "temperature")
    # a bottom-left convention without the image height
    _points_csv(src, rig, rng, n=20)
    assert_one_line_error(run("calibrate", "points", src, "-o", tmp_path / "c.toml",
                              "--pixel-origin", "bottom-left"), "height")
    assert_one_line_error(run("calibrate", "points", tmp_path / "none.csv", "-o",
                              tmp_path / "c.toml"), "none.csv", "not found")
    assert not (tmp_path / "c.toml").exists()


def _wand_files(tmp_path, rig, rng, n_frames=60):
    rec = simulate_wand(rig, rng, n_frames=n_frames, convention=HEDRICK)
    wand = tmp_path / "wand.csv"
    pd.DataFrame(rec.to_columns()).to_csv(wand, index=False)
    # axis points: origin, +x and +y at 4 mm, digitized over 3 frames
    axis_xyz = np.array([[0.0, 0, 0], [4.0, 0, 0], [0, 4.0, 0]])
    uv = project(rig.dlt, axis_xyz)  # (cams, 3, 2)
    cols = {}
    for p in range(3):
        for c in range(3):
            obs = convert_points(uv[c, p] + 0.2 * rng.standard_normal((3, 2)), OPENCV, HEDRICK,
                                 512)
            cols[f"pt{p + 1}_cam{c + 1}_X"], cols[f"pt{p + 1}_cam{c + 1}_Y"] = obs.T
    axis = tmp_path / "axis.csv"
    pd.DataFrame(cols).to_csv(axis, index=False)
    return rec, wand, axis


def test_calibrate_wand_with_axis(tmp_path, rig, rng):
    _rec, wand, axis = _wand_files(tmp_path, rig, rng)
    out = tmp_path / "calibration.toml"
    result = run("calibrate", "wand", wand, "--wand-length", 19.5, "--image-size", "512x512",
                 "--focal", 5000, "--cameras", "xy,xz,yz", "--axis", axis, "-o", out)
    assert result.exit_code == 0, result.output
    assert "wand score" in result.output and "outliers rejected" in result.output
    calib = read_calibration(out)
    assert calib.names == ("xy", "xz", "yz")
    np.testing.assert_allclose(calib.up, [0, 0, 1])
    # aligned to the axis points, the cameras image the lab frame as the true rig does
    x = rng.uniform(-4, 4, (100, 3))
    d = project(calib.dlt, x) - project(rig.dlt, x)
    assert np.sqrt(np.mean(d**2)) < 1.5  # px; the axis points carry 0.2 px noise


def test_calibrate_wand_bad_input(tmp_path, rig, rng):
    _, wand, _ = _wand_files(tmp_path, rig, rng, n_frames=40)
    out = tmp_path / "c.toml"
    assert_one_line_error(run("calibrate", "wand", wand, "--wand-length", 19.5, "--image-size",
                              "512x512", "--cameras", "xy,xz", "-o", out),
                          "3 camera(s) but 2 name(s)")
    df = pd.read_csv(wand)
    for col in df.columns:
        if "_cam1_" not in col:
            df[col] = np.nan
    one_cam = tmp_path / "one.csv"
    df.to_csv(one_cam, index=False)
    assert_one_line_error(run("calibrate", "wand", one_cam, "--wand-length", 19.5,
                              "--image-size", "512x512", "-o", out), "two or more cameras")
    three = tmp_path / "three.csv"
    pd.read_csv(wand).assign(pt3_cam1_X=1.0, pt3_cam1_Y=1.0, pt3_cam2_X=1.0, pt3_cam2_Y=1.0,
                             pt3_cam3_X=1.0, pt3_cam3_Y=1.0).to_csv(three, index=False)
    assert_one_line_error(run("calibrate", "wand", three, "--wand-length", 19.5,
                              "--image-size", "512x512", "-o", out), "exactly 2 points")
    result = run("calibrate", "wand", wand, "--wand-length", 19.5, "-o", out)
    assert result.exit_code == 2 and "--image-size" in result.output  # click usage error
    assert not out.exists()


def test_calibrate_convert_round_trip(tmp_path, rig, rng):
    csv = tmp_path / "coefs.csv"
    write_hedrick_csv(csv, rig)
    toml = tmp_path / "calibration.toml"
    result = run("calibrate", "convert", csv, toml, "--cameras", "xy,xz,yz", "--image-size",
                 "512x512")
    assert result.exit_code == 0, result.output
    calib = read_calibration(toml)
    x = rng.uniform(-4, 4, (10, 3))
    np.testing.assert_allclose(project(calib.dlt, x), project(rig.dlt, x), atol=1e-9)
    back = tmp_path / "back.csv"
    assert run("calibrate", "convert", toml, back).exit_code == 0
    np.testing.assert_allclose(np.loadtxt(back, delimiter=","), np.loadtxt(csv, delimiter=","),
                               rtol=1e-12, atol=1e-12)
    assert_one_line_error(run("calibrate", "convert", csv, toml, "--cameras", "a,b"),
                          "3 camera column(s) but 2")
    assert_one_line_error(run("calibrate", "convert", csv, tmp_path / "x.json"),
                          "unknown calibration file type")


@pytest.mark.parametrize("args", [["--help"], ["calibrate", "--help"]])
def test_help(args):
    assert run(*args).exit_code == 0
