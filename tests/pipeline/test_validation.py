"""Closed loop: known gains through movies, reconstruction and the controller fit."""

from pathlib import Path

import pytest

from pipeline.sim.dynamics import Controller
from pipeline.sim.generate import GenerateOptions, generate_movie
from pipeline.validation import PAPER_SPREAD, closed_loop

SAMPLE = Path(__file__).resolve().parents[2] / "sample_data" / "pitch-up"


def _check(r):
    for which in ("reconstructed", "from_truth"):
        err = r.errors(which)
        for k, tol in PAPER_SPREAD.items():
            assert abs(err[k]) <= tol, (which, k, err[k])
        assert all(r.covered(which).values()), (which, r.covered(which))
    # exact kinematics recover the gains at least as well (within a small margin)
    for k, tol in PAPER_SPREAD.items():
        assert abs(r.errors("from_truth")[k]) <= abs(r.errors("reconstructed")[k]) + 0.1 * tol
    assert abs(r.latency_error_ms) <= r.beat_period_ms
    assert abs(r.correction_error_ms) <= 2.0


def test_closed_loop_on_the_sample_movie(sample_outputs):
    # the sample as `hullrec process` reconstructed it: its outputs are current, so reused
    assert sample_outputs.proc.returncode == 0, sample_outputs.proc.stderr[-2000:]
    stamp = (sample_outputs.movie / "kinematics.csv").stat().st_mtime_ns
    r = closed_loop(SAMPLE, sample_outputs.out)
    assert (sample_outputs.movie / "kinematics.csv").stat().st_mtime_ns == stamp
    assert r.true_gains == {"K_i": 0.3, "K_p_ms": 7.0, "delta_T_ms": 6.0}
    _check(r)
    assert r.torque_error_fraction <= 0.10


@pytest.mark.slow
@pytest.mark.parametrize("scenario, ctrl, seed", [
    ("pitch-up", Controller(k_i=0.3, k_p_ms=7.0, delay_ms=6.0), 11),
    ("pitch-down", Controller(k_i=0.45, k_p_ms=5.0, delay_ms=7.5), 12),
])
def test_closed_loop_recovers_known_gains(tmp_path, scenario, ctrl, seed):
    movie = generate_movie(tmp_path / scenario, GenerateOptions(
        scenario=scenario, controller=ctrl, seed=seed, image_size=(256, 256), mm_per_px=0.05),
        progress=False)
    r = closed_loop(movie, tmp_path / "out")
    _check(r)
    assert r.torque_error_fraction <= 0.10
