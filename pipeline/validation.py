"""Closed-loop validation: a simulated fly with known gains, reconstructed and fitted.

A movie from ``hullrec generate`` (whose ``truth.json`` records the controller the simulated
fly flew with, and whose ``truth.csv`` holds the exact kinematics and the simulator's pitch
torque) is reconstructed and analysed; the analysis is also run on ``truth.csv`` alone. The
comparison gives the recovered gains against the true ones, whether the reported confidence
intervals hold the truth, latency and correction time against those of the truth, and the
wingbeat-mean pitch torque from the reconstructed kinematics against the simulator's.

Used by ``bench/closed_loop.py`` and the tests.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .analysis.summary import analyze_table, pitch_series
from .analysis.torque import quasi_steady_torque
from .analysis.wingbeats import find_wingbeats
from .batch import process_one
from .errors import InputError

__all__ = ["PAPER_SPREAD", "ClosedLoop", "closed_loop", "compare_fit"]

#: The paper's population spread (SD) of the PI gains: the tolerance of a recovered gain.
PAPER_SPREAD = {"K_i": 0.15, "K_p_ms": 2.1, "delta_T_ms": 1.7}

_TRUE_KEYS = {"K_i": "k_i", "K_p_ms": "k_p_ms", "delta_T_ms": "delay_ms"}


@dataclass(frozen=True)
class ClosedLoop:
    """One movie's closed-loop comparison.

    Attributes
    ----------
    name : str
    true_gains : dict
        ``K_i``, ``K_p_ms``, ``delta_T_ms`` of the simulated fly.
    reconstructed, from_truth : dict
        ``summary.json`` of the analysis of the reconstructed kinematics and of ``truth.csv``.
    torque_error_fraction : float
        Largest |wingbeat-mean pitch torque (reconstructed kinematics) − simulator's| over the
        range of the simulator's wingbeat means.
    beat_period_ms : float
    """

    name: str
    true_gains: dict
    reconstructed: dict
    from_truth: dict
    torque_error_fraction: float
    beat_period_ms: float

    def errors(self, which: str = "reconstructed") -> dict:
        """Fitted minus true gain, per gain, for ``reconstructed`` or ``from_truth``."""
        return compare_fit(getattr(self, which)["controller"], self.true_gains)["error"]

    def covered(self, which: str = "reconstructed") -> dict:
        """Whether each true gain lies inside the fit's confidence interval."""
        return compare_fit(getattr(self, which)["controller"], self.true_gains)["covered"]

    @property
    def latency_error_ms(self) -> float:
        return _diff(self.reconstructed["latency_ms"], self.from_truth["latency_ms"])

    @property
    def correction_error_ms(self) -> float:
        return _diff(self.reconstructed["correction_time_ms"],
                     self.from_truth["correction_time_ms"])


def _diff(a, b) -> float:
    return float(a - b) if a is not None and b is not None else float("nan")


def compare_fit(fit: dict | None, true_gains: dict) -> dict:
    """Errors and interval coverage of a ``controller`` entry of ``summary.json``."""
    if fit is None:
        nan = {k: float("nan") for k in PAPER_SPREAD}
        return {"error": nan, "covered": {k: False for k in PAPER_SPREAD}}
    err = {k: float(fit[k] - true_gains[k]) for k in PAPER_SPREAD}
    cov = {k: bool(fit[f"{k}_ci"][0] <= true_gains[k] <= fit[f"{k}_ci"][1])
           for k in PAPER_SPREAD}
    return {"error": err, "covered": cov}


def closed_loop(movie: str | Path, out_root: str | Path) -> ClosedLoop:
    """Reconstruct a generated movie, analyse it and its truth, and compare.

    Parameters
    ----------
    movie : path
        A ``hullrec generate`` movie directory (``truth.csv``, ``truth.json``).
    out_root : path
        ``hullrec process`` output root: the movie is reconstructed into ``OUT/MOVIE/``
        unless that folder already holds its complete, current outputs (as
        ``hullrec process`` would skip it).

    Raises
    ------
    InputError
        The movie could not be reconstructed.
    """
    movie = Path(movie)
    info = json.loads((movie / "truth.json").read_text())
    ctrl = info["controller"]
    if ctrl["kind"] != "pi" or ctrl["mode"] != "continuous":
        raise ValueError(f"{movie}: the simulated fly's controller is {ctrl['kind']} "
                         f"({ctrl['mode']}), not a continuous PI")
    true_gains = {k: float(ctrl[v]) for k, v in _TRUE_KEYS.items()}
    fps, onset = float(info["fps"]), int(info["onset_frame"])
    outcome = process_one(movie, Path(out_root))
    if outcome.status == "failed":
        raise InputError(outcome.message)
    kin_csv = Path(out_root) / movie.name / "kinematics.csv"
    kin = pd.read_csv(kin_csv)
    truth = pd.read_csv(movie / "truth.csv")
    _, rec = analyze_table(kin, fps, onset, name=str(kin_csv))
    # the truth's pitch as a tracker would report it (asin, docs/conventions.md), so that both
    # analyses read the same quantity
    _, ref = analyze_table(truth.drop(columns="body_pitch_continuous_deg", errors="ignore"),
                           fps, onset, name=str(movie / "truth.csv"))
    # torque: the same beats (from the truth's strokes) for both
    t, _ = pitch_series(truth, fps, onset)
    beats = find_wingbeats(t, truth["left_stroke_deg"].to_numpy(float),
                           truth["right_stroke_deg"].to_numpy(float))
    tq_rec = beats.means(quasi_steady_torque(kin, fps)[:, 1] * 1e9)
    tq_sim = beats.means(truth["pitch_torque_nNm"].to_numpy(float))
    span = float(np.nanmax(tq_sim) - np.nanmin(tq_sim))
    frac = float(np.nanmax(np.abs(tq_rec - tq_sim)) / span) if span > 0 else float("nan")
    return ClosedLoop(name=movie.name, true_gains=true_gains, reconstructed=rec,
                      from_truth=ref, torque_error_fraction=frac,
                      beat_period_ms=float(np.median(np.diff(beats.t_ms))))
