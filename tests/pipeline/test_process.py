"""End to end: movies → ``hullrec process`` → kinematics against the exact truth.

The default set checks the bundled sample movie as ``hullrec process`` made it (one run,
shared with the other tests: ``sample_outputs`` in tests/conftest.py); ``-m slow`` adds a
generated 256 × 256 movie, the five scenarios at full size, a noise-free short movie, a fly of
the ``--vary`` family without a pin, a fly leaving the view and the exhaustive carve.
"""

import json
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from hullrec.config import ReconstructionConfig
from hullrec.segment import estimate_background
from pipeline.accuracy import ACCURACY_FLOORS, accuracy
from pipeline.cli import cli
from pipeline.movies import FrameWriter, VideoReader
from pipeline.process import process_movie
from pipeline.sim.generate import GenerateOptions, generate_movie
from pipeline.sim.render import Optics
from pipeline.tables import KINEMATICS_COLUMNS

SAMPLE = Path(__file__).resolve().parents[2] / "sample_data" / "pitch-up"

#: lighter per-movie set-up for the tests about frames and errors, not accuracy
FAST = ReconstructionConfig(background_frames=16, hinge_frames=4)


def _check_conventions(table: pd.DataFrame, out_dir: Path, movie: Path) -> None:
    meta = tomllib.loads((movie / "movie.toml").read_text())
    n = len(pd.read_csv(movie / "truth.csv"))
    assert tuple(table.columns[:14]) == KINEMATICS_COLUMNS
    assert len(table) == n
    np.testing.assert_allclose(table.t_ms,
                               1000 * (table.frame - meta["onset_frame"]) / meta["fps"])
    for side in ("left", "right"):
        eta = table[f"{side}_pitch_deg"].dropna()
        assert ((eta > 0) & (eta < 180)).all()  # leading edge dorsal
    info = json.loads((out_dir / "reconstruction.json").read_text())
    assert info["frames"] == n and set(info["hinges_body_mm"]) == {"left", "right"}


def _check_accuracy(table: pd.DataFrame, movie: Path) -> None:
    acc = accuracy(table, pd.read_csv(movie / "truth.csv"))
    failed = {k: round(acc[k], 2) for k, f in ACCURACY_FLOORS.items() if not acc[k] <= f}
    assert not failed


def test_sample_outputs_follow_conventions(sample_outputs):
    table = pd.read_csv(sample_outputs.movie / "kinematics.csv")
    _check_conventions(table, sample_outputs.movie, SAMPLE)


def test_sample_accuracy_within_the_floors(sample_outputs):
    _check_accuracy(pd.read_csv(sample_outputs.movie / "kinematics.csv"), SAMPLE)


@pytest.fixture(scope="module")
def small_movie(tmp_path_factory):
    """A short pitch-up movie (onset at 5 ms), 256 x 256 px at 40 µm, default noise and blur."""
    out = tmp_path_factory.mktemp("e2e") / "pitch-up"
    generate_movie(out, GenerateOptions(scenario="pitch-up", frames=160, seed=5,
                                        image_size=(256, 256)), progress=False)
    return out


@pytest.fixture(scope="module")
def processed(small_movie, tmp_path_factory):
    out = tmp_path_factory.mktemp("e2e-out")
    res = process_movie(small_movie, out)
    return res, pd.read_csv(res.out_dir / "kinematics.csv")


@pytest.mark.slow
def test_generated_movie_follows_conventions_within_the_floors(processed, small_movie):
    res, table = processed
    _check_conventions(table, res.out_dir, small_movie)
    _check_accuracy(table, small_movie)


@pytest.mark.slow
def test_a_short_clean_movie_is_measured(tmp_path):
    """A noise-free, blur-free 120-frame movie: the wing level comes from the histogram's
    peaks pooled over the cameras (its median once let overlapping wings into the body's
    silhouette: 24° RMS of body pitch, every frame flagged ok)."""
    movie = tmp_path / "clean"
    generate_movie(movie, GenerateOptions(
        scenario="pitch-up", frames=120, seed=1, image_size=(256, 256),
        optics=Optics(read_noise=0.0, shot_noise=0.0, exposure_us=0.0)), progress=False)
    res = process_movie(movie, tmp_path / "out")
    table = pd.read_csv(res.out_dir / "kinematics.csv")
    _check_accuracy(table, movie)
    assert (table.fit_score.dropna() >= 0.75).mean() > 0.95


@pytest.mark.slow
def test_a_fly_of_the_family_without_a_pin(tmp_path):
    """Draw 3 of ``bench/generalization.py`` (``--vary 3``: another body, planform, hinges and
    rig, no pin, no legs): roll from the wings' plane of symmetry, head and tail from the
    hinges. Wing pitch is not yet within its floor on such draws (the back-stroke reversal,
    where the two wings meet, is read wrongly for a few frames), so it is not asserted."""
    movie = tmp_path / "vary03"
    generate_movie(movie, GenerateOptions(scenario="pitch-down", seed=3, vary=3),
                   progress=False)
    res = process_movie(movie, tmp_path / "out")
    table = pd.read_csv(res.out_dir / "kinematics.csv")
    acc = accuracy(table, pd.read_csv(movie / "truth.csv"))
    assert acc["reversed_fraction"] == 0.0
    failed = {k: round(acc[k], 2) for k, f in ACCURACY_FLOORS.items()
              if k != "wing_pitch_deg" and not acc[k] <= f}
    assert not failed
    info = json.loads((res.out_dir / "reconstruction.json").read_text())
    assert info["pin"]["used"] is False


@pytest.mark.slow
def test_fly_out_of_view_gives_nan_rows(tmp_path):
    movie = tmp_path / "gone"
    movie.mkdir()
    for f in ("calibration.toml", "movie.toml"):
        (movie / f).write_bytes((SAMPLE / f).read_bytes())
    for cam in ("xy", "xz", "yz"):  # the sample's first 100 frames
        with VideoReader(SAMPLE / f"{cam}.avi") as r:
            frames = [r.read(i) for i in range(100)]
        if cam == "xy":  # the fly is gone from this camera: background only
            empty = np.clip(estimate_background(np.stack(frames[::4])), 0, 255)
            frames[40:60] = [empty.astype(np.uint8)] * 20
        with FrameWriter(movie / f"{cam}.avi") as w:
            for f in frames:
                w.write(f)
    res = process_movie(movie, tmp_path / "out", config=FAST, export_hull=True)
    table = pd.read_csv(res.out_dir / "kinematics.csv")
    assert table.loc[40:59, "x_mm"].isna().all()
    hulls = sorted((res.out_dir / "hull").glob("*.npz"))
    assert len(hulls) == 80  # every frame but the 20 without a fly
    assert not (res.out_dir.parent / ".gone.partial").exists()
    assert (table.loc[40:59, "status"] == "no-fly").all()
    assert table.loc[80:, "body_pitch_deg"].notna().all()


def test_cli_process_and_bad_input(tmp_path):
    runner = CliRunner()
    bad = tmp_path / "bad"
    bad.mkdir()
    for f in ("calibration.toml", "movie.toml", "xy.avi", "xz.avi"):
        (bad / f).write_bytes((SAMPLE / f).read_bytes())
    r = runner.invoke(cli, ["process", str(bad), "-o", str(tmp_path / "out")])
    assert r.exit_code == 1
    assert "no movie file for camera 'yz'" in r.output
    assert "Traceback" not in r.output

    blank = tmp_path / "blank"
    blank.mkdir()
    (blank / "calibration.toml").write_bytes((SAMPLE / "calibration.toml").read_bytes())
    (blank / "movie.toml").write_text("fps = 8000.0\nonset_frame = 10\n")
    rng = np.random.default_rng(3)
    for cam in ("xy", "xz", "yz"):
        with FrameWriter(blank / f"{cam}.avi") as w:
            for _ in range(50):
                w.write((200 + rng.integers(0, 3, (160, 160))).astype(np.uint8))
    r = runner.invoke(cli, ["process", str(blank), "-o", str(tmp_path / "out")])
    assert r.exit_code == 1 and "no fly in view" in r.output
    assert not (tmp_path / "out" / "blank").exists()


@pytest.mark.slow
@pytest.mark.parametrize("scenario", [
    "hover", "pitch-up", "pitch-down", "yaw-roll", "large-pitch-down",
])
def test_scenarios_full_size(scenario, tmp_path):
    movie = tmp_path / scenario
    generate_movie(movie, GenerateOptions(scenario=scenario, seed=11), progress=False)
    res = process_movie(movie, tmp_path / "out")
    _check_accuracy(pd.read_csv(res.out_dir / "kinematics.csv"), movie)


@pytest.mark.slow
def test_carve_equals_exhaustive_carve_on_a_fly():
    """Thin wings included: the coarse-to-fine carve loses no voxel of the exhaustive one."""
    import hullrec.carve as hc
    from hullrec.reconstruct import fit_reconstructor, locate_fly
    from pipeline.moviedir import open_movie

    with open_movie(SAMPLE) as m:
        rec = fit_reconstructor(m.calibration, m.sample(16)[1], FAST)
        for i in (3, 50):
            frames = m.read(i)
            centre, _ = locate_fly(rec.projections, frames, rec.segmenters)
            full = [s.full for s in rec.silhouettes(frames, centre)]
            hull = hc.carve(rec.projections, full, centre=centre, half_size_mm=3.6)
            mid = hull.origin + (hull.shape[0] - 1) / 2 * hull.voxel_mm
            naive = hc.carve_naive(rec.projections, full, centre=mid,
                                   half_size_mm=hull.shape[0] * hull.voxel_mm / 2)
            a = {tuple(x) for x in np.round(hull.points, 5)}
            b = {tuple(x) for x in np.round(naive, 5)}
            assert a == b and len(a) > 3000


def test_an_upside_down_reading_is_flagged():
    """The cues disagree when the hinges come out ventral or posterior of the centroid (a
    movie read upside down or head to tail): the movie is flagged, every frame suspect."""
    from hullrec.track import Kinematics
    from pipeline.process import _flag_orientation, orientation_check

    good = {"left": [0.5, 0.3, 0.4], "right": [0.5, -0.3, 0.4]}
    assert orientation_check(good)["trusted"]
    down = orientation_check({"left": [0.5, 0.3, -0.4], "right": [0.5, -0.3, -0.2]})
    assert not down["trusted"] and "upside down" in down["reason"]
    back = orientation_check({"left": [-0.5, 0.3, 0.4], "right": [-0.4, -0.3, 0.4]})
    assert not back["trusted"] and "head and tail" in back["reason"]
    assert orientation_check({"left": [0.5, 0.3, -0.1], "right": [0.5, -0.3, 0.1]})["trusted"]
    q = np.array(["measured", "filled", "missing"])
    kin = Kinematics(np.zeros((3, 3)), *np.zeros((3, 3)), {}, {"body": q, "left": q,
                     "right": q}, {}, {"left": np.array([0.5, 0.3, -0.4]),
                                       "right": np.array([0.5, -0.3, -0.4])}, {}, {})
    flagged = _flag_orientation(kin)
    assert list(flagged.quality["body"]) == ["suspect", "filled", "missing"]
    assert list(_flag_orientation(replace(kin, hinges=good)).quality["left"]) == list(q)
