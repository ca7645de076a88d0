"""Perturbation response: maximum pitch deflection, correction time, latency."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import uniform_filter1d

__all__ = ["LATENCY_THRESHOLD_DEG", "Timing", "perturbation_timing", "pitch_reference"]

#: The paper's latency criterion: the first wingbeat with |Δφ_front| above this (deg).
LATENCY_THRESHOLD_DEG = 4.0


@dataclass(frozen=True)
class Timing:
    """Response to the perturbation (None where not defined).

    Attributes
    ----------
    pitch_ref_deg : float
        Mean body pitch before the onset.
    max_deflection_deg : float
        Largest wingbeat-mean pitch change after the onset (signed, + nose up).
    max_deflection_ms : float
    correction_time_ms : float or None
        From the onset until 90 % of the deflection is recovered (the wingbeat-mean
        deflection back within 10 % of its maximum).
    latency_ms : float or None
        Time of the first wingbeat after the onset whose Δφ_front exceeds 4° in the
        corrective direction (+ for a nose-up deflection: a larger φ_front pitches down).
    """

    pitch_ref_deg: float
    max_deflection_deg: float
    max_deflection_ms: float
    correction_time_ms: float | None
    latency_ms: float | None


def pitch_reference(t_ms: np.ndarray, pitch_deg: np.ndarray) -> float:
    """Mean pitch over the frames before the onset (the first wingbeat if there are none)."""
    pre = (t_ms < 0) & np.isfinite(pitch_deg)
    if pre.sum() < 4:
        pre = (t_ms < t_ms[0] + 4.0) & np.isfinite(pitch_deg)
    return float(np.mean(pitch_deg[pre]))


def perturbation_timing(t_ms: np.ndarray, pitch_deg: np.ndarray, beat_t_ms: np.ndarray,
                        delta_phi_front_deg: np.ndarray, *, beat_ms: float = 4.0,
                        window_ms: float = 80.0) -> Timing:
    """Deflection, correction time and latency of a pitch perturbation starting at t = 0.

    Parameters
    ----------
    t_ms, pitch_deg : numpy.ndarray, shape (n,)
        Body pitch per frame (deg).
    beat_t_ms, delta_phi_front_deg : numpy.ndarray, shape (k,)
        Wingbeat times and front stroke angle change from the pre-onset baseline.
    beat_ms : float
        Wingbeat period, for the running mean that removes the in-stroke pitch oscillation.
    window_ms : float
        The maximum deflection is sought within this time after the onset.
    """
    t = np.asarray(t_ms, float)
    p = np.asarray(pitch_deg, float)
    ref = pitch_reference(t, p)
    fin = np.isfinite(p)
    filled = np.interp(t, t[fin], p[fin])
    k = max(1, round(beat_ms / np.median(np.diff(t))))
    smooth = uniform_filter1d(filled, k, mode="nearest") - ref
    after = (t >= 0) & (t <= window_ms)
    if not after.any():
        return Timing(ref, float("nan"), float("nan"), None, None)
    i = np.flatnonzero(after)[np.argmax(np.abs(smooth[after]))]
    dmax = float(smooth[i])
    back = np.flatnonzero((t > t[i]) & (np.abs(smooth) <= 0.1 * abs(dmax)))
    correction = float(t[back[0]]) if len(back) else None
    sign = np.sign(dmax)
    corrective = (beat_t_ms > 0) & (sign * delta_phi_front_deg > LATENCY_THRESHOLD_DEG)
    latency = float(beat_t_ms[corrective][0]) if corrective.any() else None
    return Timing(ref, dmax, float(t[i]), correction, latency)
