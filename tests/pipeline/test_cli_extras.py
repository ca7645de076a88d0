"""A core install runs every command; a feature of a missing extra fails with one line.

The command line runs in a subprocess in which the optional extras' modules (pims, Dask, the
test tools) cannot be imported, as after a plain ``pip install .``.
"""

import shutil
from pathlib import Path

import pandas as pd

from pipeline.tables import KINEMATICS_COLUMNS

SAMPLE = Path(__file__).resolve().parents[2] / "sample_data" / "pitch-up"

COMMANDS = [[], ["calibrate"], ["calibrate", "points"], ["calibrate", "wand"],
            ["calibrate", "convert"], ["simulate"], ["generate"], ["process"], ["analyze"],
            ["report"]]


def test_the_sample_is_processed_without_extras(sample_outputs):
    proc = sample_outputs.proc
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    assert "1 of 1 movies ok" in proc.stdout
    for f in ("kinematics.csv", "wingbeats.csv", "summary.json", "report.png",
              "reconstruction.json"):
        assert (sample_outputs.movie / f).stat().st_size > 0, f
    table = pd.read_csv(sample_outputs.movie / "kinematics.csv")
    assert tuple(table.columns[:14]) == KINEMATICS_COLUMNS and len(table) == 440


def test_every_command_runs_without_extras(without_extras, sample_outputs, tmp_path):
    calib = SAMPLE / "calibration.toml"
    runs = [[*c, "--help"] for c in COMMANDS] + [
        ["calibrate", "convert", str(calib), str(tmp_path / "coefs.csv")],
        ["simulate", "--controller", "pi", "--settle-ms", "10", "--end-ms", "20",
         "-o", str(tmp_path / "sim.csv")],
        ["generate", str(tmp_path / "gen"), "--scenario", "hover", "--frames", "3",
         "--image-size", "64x48", "--mm-per-px", "0.2"],
        ["analyze", str(SAMPLE / "truth.csv"), "--fps", "8000", "--onset-frame", "80",
         "-o", str(tmp_path / "analysis")],
        ["report", str(sample_outputs.movie)],
    ]
    res = without_extras.invoke_many(runs, tmp_path)
    assert sorted(res["hidden"]) == sorted(without_extras.modules)  # the extras are hidden
    for r in res["runs"]:
        assert r["exit_code"] == 0 and r["exception"] is None, (r["args"], r["output"],
                                                                  r["exception"])
    for r in res["runs"][:len(COMMANDS)]:
        assert r["output"].startswith("Usage: ")
    assert (tmp_path / "coefs.csv").stat().st_size > 0
    assert len(pd.read_csv(tmp_path / "sim.csv")) > 10
    assert len(pd.read_csv(tmp_path / "gen" / "truth.csv")) == 3
    assert (tmp_path / "gen" / "xy.avi").is_file()
    assert (tmp_path / "analysis" / "summary.json").is_file()


def _one_line_error(run: dict, text: str) -> str:
    """The line that names ``text`` (the batch logs a movie's failure as it happens and again
    in its closing table: the same one-line message); no traceback anywhere."""
    lines = [ln for ln in run["output"].splitlines() if text in ln]
    assert 1 <= len(lines) <= 2, run["output"]
    assert all(ln.endswith(lines[0][-60:]) for ln in lines), lines
    assert "Traceback" not in run["output"] and run["exception"] is None
    return lines[-1]


def test_a_missing_extra_is_named_in_one_line(without_extras, tmp_path):
    cine = tmp_path / "cine-movie"
    cine.mkdir()
    shutil.copy(SAMPLE / "calibration.toml", cine)
    shutil.copy(SAMPLE / "movie.toml", cine)
    for cam in ("xy", "xz", "yz"):
        (cine / f"{cam}.cine").write_bytes(b"\0" * 64)
    res = without_extras.invoke_many([
        ["process", str(cine), "-o", str(tmp_path / "out")],
        ["process", str(SAMPLE), "-o", str(tmp_path / "out2"), "--scheduler",
         "tcp://127.0.0.1:9"],
    ], tmp_path)
    cine_run, dask_run = res["runs"]
    assert cine_run["exit_code"] == 1
    line = _one_line_error(cine_run, "hullrec[cine]")
    assert "xy.cine: reading .cine needs pims" in line
    assert not (tmp_path / "out" / "cine-movie").exists()
    assert dask_run["exit_code"] == 1
    line = _one_line_error(dask_run, "hullrec[cluster]")
    assert line.startswith("Error: --scheduler needs Dask")
    assert not (tmp_path / "out2").exists() or not any((tmp_path / "out2").iterdir())
