"""``hullrec generate`` writes a complete, self-consistent, reproducible movie directory."""

import json
import re
import tomllib

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from calibration import project, read_calibration
from pipeline.cli import cli
from pipeline.errors import InputError
from pipeline.movies import iter_frames
from pipeline.sim.generate import GenerateOptions, generate_movie
from pipeline.tables import KINEMATICS_COLUMNS


@pytest.fixture(scope="module")
def pitch_up(tmp_path_factory):
    out = tmp_path_factory.mktemp("gen") / "pitch-up"
    # a given pulse, about what the search finds for the scenario's +25° (the search itself is
    # tested in test_dynamics): these tests are about the movie's files
    generate_movie(out, GenerateOptions(scenario="pitch-up", frames=120, seed=3,
                                        image_size=(320, 288), pulse_accel=9.3e3),
                   progress=False)
    return out


def test_movie_directory_is_complete(pitch_up):
    names = sorted(p.name for p in pitch_up.iterdir())
    assert names == ["calibration.toml", "movie.toml", "truth.csv", "truth.json", "xy.avi",
                     "xz.avi", "yz.avi"]
    meta = tomllib.loads((pitch_up / "movie.toml").read_text())
    assert meta["fps"] == 8000.0 and meta["onset_frame"] == 40 and meta["pulse_ms"] == 5.0
    truth = pd.read_csv(pitch_up / "truth.csv")
    assert tuple(truth.columns[:14]) == KINEMATICS_COLUMNS
    assert len(truth) == 120
    np.testing.assert_allclose(truth.t_ms, 1000 * (truth.frame - 40) / 8000)
    info = json.loads((pitch_up / "truth.json").read_text())
    for key in ("morphology", "controller", "pulse", "cameras", "optics", "seed", "stroke"):
        assert key in info
    assert info["controller"]["k_i"] == 0.3 and info["controller"]["delay_ms"] == 6.0
    calib = read_calibration(pitch_up / "calibration.toml")
    assert calib.names == ("xy", "xz", "yz")
    for name in calib.names:
        frames = list(iter_frames(pitch_up / f"{name}.avi"))
        assert len(frames) == 120
        assert frames[0].shape == (288, 320) and frames[0].dtype == np.uint8


def test_truth_matches_the_images(pitch_up):
    """The true body centroid projects onto the dark body in every camera and frame."""
    truth = pd.read_csv(pitch_up / "truth.csv")
    calib = read_calibration(pitch_up / "calibration.toml")
    pos = truth[["x_mm", "y_mm", "z_mm"]].to_numpy()
    for k, name in enumerate(calib.names):
        uv = np.rint(project(calib.cameras[k].dlt, pos)).astype(int)
        for i, frame in enumerate(iter_frames(pitch_up / f"{name}.avi")):
            background = np.median(frame)
            assert frame[uv[i, 1], uv[i, 0]] < 0.5 * background


def test_truth_angles_follow_the_scenario(pitch_up):
    truth = pd.read_csv(pitch_up / "truth.csv")
    pre = truth.t_ms < 0
    assert truth.body_pitch_deg[pre].mean() == pytest.approx(45, abs=2)
    assert truth.body_pitch_deg.max() > 55  # pitched up by the pulse (truncated movie)
    np.testing.assert_array_equal(truth.left_stroke_deg, truth.right_stroke_deg)
    assert truth.left_stroke_deg.min() < 40 and truth.left_stroke_deg.max() > 150


def test_generation_is_deterministic(tmp_path):
    opts = GenerateOptions(scenario="hover", frames=12, seed=9, image_size=(256, 256),
                           movie_format="png")
    a = generate_movie(tmp_path / "a", opts, progress=False)
    b = generate_movie(tmp_path / "b", opts, progress=False)
    assert (a / "truth.csv").read_text() == (b / "truth.csv").read_text()
    for name in ("xy", "xz", "yz"):
        fa, fb = list(iter_frames(a / name)), list(iter_frames(b / name))
        assert len(fa) == 12
        for x, y in zip(fa, fb, strict=True):
            np.testing.assert_array_equal(x, y)
    c = generate_movie(tmp_path / "c", GenerateOptions(scenario="hover", frames=12, seed=10,
                                                       image_size=(256, 256), movie_format="png"),
                       progress=False)
    assert (a / "truth.csv").read_text() != (c / "truth.csv").read_text()


def test_generate_cli(tmp_path):
    out = tmp_path / "movie"
    res = CliRunner().invoke(cli, ["generate", str(out), "--scenario", "yaw-roll", "--frames",
                                   "8", "--pulse", "9000", "--image-size", "256x256",
                                   "--format", "png", "--legs"])
    assert res.exit_code == 0, res.output
    assert len(list((out / "xz").glob("*.png"))) == 8
    truth = pd.read_csv(out / "truth.csv")
    assert truth.body_yaw_deg.iloc[0] == pytest.approx(125 - 400 * 0.005, abs=0.01)
    assert truth.body_roll_deg.abs().min() > 10
    res = CliRunner().invoke(cli, ["generate", str(out), "--frames", "8"])
    assert res.exit_code == 1 and "exists and is not empty" in res.output
    assert len(res.output.strip().splitlines()) == 1


def test_simulate_cli(tmp_path):
    out = tmp_path / "sim.csv"
    res = CliRunner().invoke(cli, ["simulate", "--pulse", "9000", "--settle-ms", "10",
                                   "--end-ms", "40", "-o", str(out)])
    assert res.exit_code == 0, res.output
    df = pd.read_csv(out)
    assert {"t_ms", "body_pitch_deg", "phi_front_deg", "pitch_torque_nNm",
            "controller"} <= set(df.columns)
    assert df.body_pitch_deg.max() > 55
    res = CliRunner().invoke(cli, ["simulate", "--pulse", "1", "--deflection", "3", "-o",
                                   str(out)])
    assert res.exit_code == 2



_CINE_ARGS = ["--frames", "6", "--pulse", "9000", "--image-size", "96x80", "--pre-ms", "0.5",
              "--seed", "4"]


def test_generate_cine(tmp_path):
    """``--format cine``: pims reads back the PNG movie's frames from an 8-bit .cine (the
    onset triggers the cameras: no onset_frame), and the same picture on a 12-bit scale from
    a 12-bit one triggered 2 frames before the onset (onset_frame 2 in movie.toml); truth.csv
    is numbered as the files are."""
    pytest.importorskip("pims")
    from pipeline.cinefile import read_cine_info
    from pipeline.movies import CineReader

    for name, extra in [("png", ["--format", "png"]),
                        ("cine8", ["--format", "cine", "--cine-bits", "8"]),
                        ("cine12", ["--format", "cine", "--trigger-offset", "-2"])]:
        r = CliRunner().invoke(cli, ["generate", str(tmp_path / name), *_CINE_ARGS, *extra])
        assert r.exit_code == 0, (name, r.output)
    out = tmp_path / "cine12"
    assert sorted(p.name for p in out.glob("*.cine")) == ["xy.cine", "xz.cine", "yz.cine"]
    onset = 4  # 0.5 ms at 8000 fps
    for name in ("xy", "xz", "yz"):
        info = read_cine_info(out / f"{name}.cine")
        assert (info.first_image_no, info.image_count) == (-onset + 2, 6)
        assert (info.bit_count, info.real_bpp, info.fps, info.exposure_ns) == (16, 12, 8000.0,
                                                                             20_000)
        assert (info.width, info.height) == (96, 80)
        png = list(iter_frames(tmp_path / "png" / name))
        with CineReader(tmp_path / "cine8" / f"{name}.cine") as r8, \
                CineReader(out / f"{name}.cine") as r12:
            assert (r8.first_frame, r8.bit_depth, r8.dtype) == (-onset, 8, np.uint8)
            assert (r12.first_frame, r12.bit_depth, r12.dtype) == (-onset + 2, 12, np.uint16)
            for i in range(6):
                np.testing.assert_array_equal(r8.read(i), png[i])
                diff = r12.read(i).astype(float) - png[i].astype(float) * 4095 / 255
                assert np.abs(diff).max() <= 4095 / 255 / 2 + 0.5
    meta = tomllib.loads((tmp_path / "cine8" / "movie.toml").read_text())
    assert "fps" not in meta and "onset_frame" not in meta  # the files and trigger say
    meta = tomllib.loads((out / "movie.toml").read_text())
    assert "fps" not in meta and meta["onset_frame"] == 2
    truth = pd.read_csv(out / "truth.csv")
    np.testing.assert_array_equal(truth.frame, np.arange(-2, 4))
    np.testing.assert_allclose(truth.t_ms, (truth.frame - 2) / 8.0)
    info = json.loads((out / "truth.json").read_text())
    assert (info["onset_frame"], info["first_frame"], info["format"]) == (2, -2, "cine")
    assert info["cine"]["real_bpp"] == 12 and info["cine"]["trigger_offset_frames"] == -2
    bad = CliRunner().invoke(cli, ["generate", str(tmp_path / "x"), "--trigger-offset", "3"])
    assert bad.exit_code == 2 and "--trigger-offset needs --format cine" in bad.output


def test_generate_drift_out_of_one_camera(tmp_path):
    """``--drift-out xz``: the path is the undrifted one plus a steady drift along xz's image
    u axis (exactly), and xz is aimed off so that the true centroid lies on its right border
    in mid-movie; the fly stays inside the other two images."""
    args = ["--scenario", "hover", "--frames", "9", "--image-size", "256x256", "--format",
            "png", "--seed", "2"]
    for name, extra in (("still", []), ("drift", ["--drift-out", "xz"])):
        r = CliRunner().invoke(cli, ["generate", str(tmp_path / name), *args, *extra])
        assert r.exit_code == 0, r.output
    out = tmp_path / "drift"
    drift = json.loads((out / "truth.json").read_text())["drift"]
    assert drift["camera"] == "xz"
    direction = np.array(drift["direction_lab"])
    assert direction @ [1.0, 0, 0] > 0.99  # xz's u grows along +x
    truth, still = pd.read_csv(out / "truth.csv"), pd.read_csv(tmp_path / "still" / "truth.csv")
    pos = truth[["x_mm", "y_mm", "z_mm"]].to_numpy()
    moved = pos - still[["x_mm", "y_mm", "z_mm"]].to_numpy()
    t = truth.t_ms.to_numpy() / 1e3
    np.testing.assert_allclose(moved, np.outer(drift["mm_per_s"] * (t - t[4]), direction),
                               atol=1e-8)
    angles = [c for c in KINEMATICS_COLUMNS if c.endswith("_deg")]
    np.testing.assert_allclose(truth[angles], still[angles], atol=1e-8)
    calib = read_calibration(out / "calibration.toml")
    uv = {c.name: project(c.dlt, pos) for c in calib.cameras}
    assert uv["xz"][4, 0] == pytest.approx(255.5, abs=1e-6)  # on the border in mid-movie
    # default speed: 40 % of the image width over the movie (the hover's own motion is tiny)
    assert uv["xz"][-1, 0] - uv["xz"][0, 0] == pytest.approx(0.4 * 256, abs=3)
    for name in ("xy", "yz"):
        assert ((uv[name] > 40) & (uv[name] < 216)).all()
        frames = list(iter_frames(out / name))
        ij = np.rint(uv[name]).astype(int)
        assert all(f[ij[i, 1], ij[i, 0]] < 0.5 * np.median(f) for i, f in enumerate(frames))
    xz = list(iter_frames(out / "xz"))
    ij = np.rint(uv["xz"]).astype(int)
    assert xz[0][ij[0, 1], ij[0, 0]] < 0.5 * np.median(xz[0])  # in view at first
    assert uv["xz"][-1, 0] > 256 + 20  # the centroid 20 px beyond the border at the end
    # the shift is an exact change of the camera: the still rig's xz moved by shift_px
    still_cal = read_calibration(tmp_path / "still" / "calibration.toml")
    shifted = project(still_cal.cameras[1].dlt, pos) + np.array([drift["shift_px"], 0.0])
    np.testing.assert_allclose(uv["xz"], shifted, atol=1e-6)
    for extra, message in ((["--drift-mm-per-s", "100"], "needs --drift-out"),
                           (["--drift-out", "xy", "--vary", "3"], "cannot be combined")):
        bad = CliRunner().invoke(cli, ["generate", str(tmp_path / "x"), "--frames", "9", *extra])
        assert bad.exit_code == 2 and message in bad.output, bad.output
    with pytest.raises(InputError, match="no such camera"):
        generate_movie(tmp_path / "y", GenerateOptions(scenario="hover", frames=3,
                                                       drift_out="side"), progress=False)


@pytest.mark.parametrize("extra, message", [
    (["--trigger-offset", "3000000000"], r"image numbers -3000000004\.\.-2999999999 out of "
                                         r"range"),
    (["--exposure-us", "4300000"], r"exposure 4300000000 ns out of range"),
    (["--image-size", "70000x80"], r"image size 70000×80 out of range"),
])
def test_a_cine_header_that_cannot_be_written_is_a_clear_error(tmp_path, extra, message):
    """Numbers a .cine header cannot hold: a one-line error naming the movie, before any
    work, and nothing written."""
    out = tmp_path / "big"
    r = CliRunner().invoke(cli, ["generate", str(out), *_CINE_ARGS, "--format", "cine", *extra])
    assert r.exit_code == 1 and "Traceback" not in r.output, r.output
    assert f"{out}: a .cine header cannot hold this movie" in r.output
    assert len(r.output.strip().splitlines()) == 1
    assert re.search(message, r.output), r.output
    assert list(tmp_path.iterdir()) == []


def test_a_render_error_closes_every_camera_file(tmp_path, monkeypatch):
    """A failure while rendering: no camera file left open, no folder left behind."""
    import os

    from pipeline.sim import generate

    calls = []

    def fail_on_the_second(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("render failed")
        return real(self, *args, **kwargs)

    real = generate.Renderer.render
    monkeypatch.setattr(generate.Renderer, "render", fail_on_the_second)
    opts = GenerateOptions(scenario="hover", frames=4, seed=1, image_size=(48, 40),
                           pulse_accel=0.0, movie_format="cine")
    fd_dir = "/proc/self/fd"
    with pytest.raises(RuntimeError, match="render failed") as err:
        generate_movie(tmp_path / "m", opts, progress=False)
    assert err.value is not None  # (the traceback, and its frames, are still alive here)
    if os.path.isdir(fd_dir):
        open_files = []
        for fd in os.listdir(fd_dir):
            try:
                open_files.append(os.readlink(os.path.join(fd_dir, fd)))
            except OSError:
                continue
        assert not [f for f in open_files if str(tmp_path) in f], open_files
    assert list(tmp_path.iterdir()) == []
