"""Reports: one movie's report.png, the experiment summary, ``hullrec report``."""

import shutil
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from pipeline.analysis import analyze_file
from pipeline.cli import cli
from pipeline.errors import InputError
from pipeline.report import experiment_table, write_experiment_report, write_movie_report

SAMPLE = Path(__file__).resolve().parents[2] / "sample_data" / "pitch-up"


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    """An output root with two analysed movies (the sample's exact kinematics)."""
    root = tmp_path_factory.mktemp("out")
    for name in ("a", "b"):
        d = root / name
        d.mkdir()
        shutil.copy(SAMPLE / "truth.csv", d / "kinematics.csv")
        analyze_file(d / "kinematics.csv", d, fps=8000.0, onset_frame=80)
    return root


def test_movie_report(outputs):
    png = write_movie_report(outputs / "a", pulse_ms=5.0)
    assert png == outputs / "a" / "report.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 50_000


def test_experiment_summary(outputs):
    table = experiment_table(outputs)
    assert list(table.movie) == ["a", "b"]
    row = table.iloc[0]
    assert row.K_i_lo <= row.K_i <= row.K_i_hi
    assert row.max_pitch_deflection_deg == pytest.approx(25, abs=1.5)
    # pitched up: the largest corrective acceleration is nose-down, with φ_front raised
    assert row.pitch_acceleration_rad_s2 < 0 and row.delta_phi_front_deg > 4
    csv, png = write_experiment_report(outputs)
    saved = pd.read_csv(csv)
    assert list(saved.movie) == ["a", "b", "mean", "sd"]
    assert saved.loc[2, "latency_ms"] == pytest.approx(row.latency_ms)
    assert saved.loc[3, "latency_ms"] == pytest.approx(0.0)
    assert png.stat().st_size > 20_000


def test_report_command(outputs, tmp_path):
    runner = CliRunner()
    res = runner.invoke(cli, ["report", str(outputs / "b")])
    assert res.exit_code == 0, res.output
    assert (outputs / "b" / "report.png").exists()
    res = runner.invoke(cli, ["report", str(outputs)])
    assert res.exit_code == 0 and "experiment_summary.csv" in res.output
    res = runner.invoke(cli, ["report", str(tmp_path)])
    assert res.exit_code != 0 and "neither a movie's output folder" in res.output


def test_report_of_an_unanalysed_folder(tmp_path):
    (tmp_path / "kinematics.csv").write_text("frame\n0\n")
    with pytest.raises(InputError, match=r"wingbeats\.csv not found"):
        write_movie_report(tmp_path)
