"""Which wing angle corrects pitch: the paper's Fig. 4 calculation.

Two wingbeats of one movie are compared: a *non-manoeuvring* beat (wholly before the onset,
with the smallest net pitch torque) and a *corrective* beat (after the onset, with the largest
torque against the deflection). Each beat's stroke φ, deviation θ and wing pitch η of both
wings are resampled on a common phase grid (0 at the beat's front flip, 1 at the next), and
for each of the 8 combinations of the three angles taken from one beat or the other the pitch
torque of rigid wings on a body held still is computed with the shared quasi-steady model
(:func:`pipeline.aero.still_body_pitch_torque`; hinges above the centre of mass). The torque
is integrated twice over one wingbeat, from rest, to the change of body pitch it would cause::

    Δθ = (1/I) ∫₀ᵀ (T − t) τ(t) dt

signed so that positive corrects (against the deflection). A combination's *share* is its
change beyond the all-non-manoeuvring combination, as a percentage of the all-corrective
combination's: the all-non-manoeuvring combination has 0 % and the all-corrective one 100 %
by construction. The common beat duration ``T`` is the mean of the two beats' durations.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product

import numpy as np
from scipy.integrate import trapezoid
from scipy.interpolate import CubicSpline

from hullrec.morphology import Morphology

from ..aero import still_body_pitch_torque

__all__ = ["ANGLES", "Attribution", "Combination", "beat_still_torque",
           "wing_angle_attribution"]

#: The three wing angles, as in the kinematics columns ``{side}_{angle}_deg``.
ANGLES = ("stroke", "deviation", "pitch")
_SIDES = ("left", "right")


@dataclass(frozen=True)
class Combination:
    """One combination of wing angles.

    Attributes
    ----------
    corrective : tuple of str
        The angles taken from the corrective beat (the others from the non-manoeuvring beat).
    delta_pitch_deg : float
        Corrective-signed body-pitch change over one wingbeat from rest (deg), beyond that of
        the all-non-manoeuvring combination.
    mean_torque_nNm : float
        Wingbeat-mean pitch torque (nN·m, + nose up).
    share_pct : float
        ``(Δθ − Δθ_none) / (Δθ_all − Δθ_none)`` in percent (NaN when the all-corrective
        change is nil).
    """

    corrective: tuple[str, ...]
    delta_pitch_deg: float
    mean_torque_nNm: float
    share_pct: float

    @property
    def label(self) -> str:
        """``"stroke+pitch"``, ``"none"``, ``"stroke+deviation+pitch"``, ..."""
        return "+".join(self.corrective) or "none"


@dataclass(frozen=True)
class Attribution:
    """The 8 combinations of one movie (see the module notes).

    Attributes
    ----------
    baseline_beat, corrective_beat : int
        Indices of the two beats in the movie's wingbeats.
    baseline_t_ms, corrective_t_ms : float
        Their front-flip times (ms from the onset).
    period_ms : float
        Common beat duration used.
    direction : int
        +1 when the correction is nose up (a nose-down deflection), −1 otherwise.
    correction_deg : float
        ``Δθ_all − Δθ_none`` (deg), the change the shares are relative to.
    combinations : tuple of Combination
        All 8, in the order none, stroke, deviation, pitch, stroke+deviation, stroke+pitch,
        deviation+pitch, all.
    """

    baseline_beat: int
    baseline_t_ms: float
    corrective_beat: int
    corrective_t_ms: float
    period_ms: float
    direction: int
    correction_deg: float
    combinations: tuple[Combination, ...]

    def share(self, *angles: str) -> float:
        """Share (%) of the combination whose corrective angles are exactly ``angles``."""
        want = set(angles)
        return next(c.share_pct for c in self.combinations if set(c.corrective) == want)

    def to_dict(self) -> dict:
        """Plain values for ``summary.json``: the beats and ``combinations`` as a list of
        ``{corrective, label, delta_pitch_deg, mean_torque_nNm, share_pct}``."""
        return {
            "baseline_beat": self.baseline_beat, "baseline_t_ms": self.baseline_t_ms,
            "corrective_beat": self.corrective_beat, "corrective_t_ms": self.corrective_t_ms,
            "period_ms": self.period_ms, "direction": self.direction,
            "correction_deg": self.correction_deg,
            "combinations": [{"corrective": list(c.corrective), "label": c.label,
                              "delta_pitch_deg": c.delta_pitch_deg,
                              "mean_torque_nNm": c.mean_torque_nNm,
                              "share_pct": c.share_pct} for c in self.combinations],
        }


def _order() -> list[tuple[str, ...]]:
    combos = [tuple(a for a, on in zip(ANGLES, mask, strict=True) if on)
              for mask in product((False, True), repeat=3)]
    return sorted(combos, key=lambda c: (len(c), [ANGLES.index(a) for a in c]))


def _beat_phase(angles_deg: dict, start: int, stop: int, n: int, margin: int = 3):
    """The beat's angles on the phase grid ``u = 0..1`` (n + 1 points), radians; None when a
    value is missing over the beat (or its first neighbours)."""
    n_frames = len(next(iter(angles_deg.values())))
    lo, hi = max(0, start - margin), min(n_frames - 1, stop + margin)
    frames = np.arange(lo, hi + 1)
    x = (frames - start) / (stop - start)
    u = np.linspace(0.0, 1.0, n + 1)
    out = {}
    for key, series in angles_deg.items():
        seg = np.asarray(series[lo:hi + 1], float)
        if not np.isfinite(seg).all():
            return None
        out[key] = np.radians(CubicSpline(x, np.unwrap(seg, period=360.0))(u))
    return out


def _angles_deg(table) -> dict:
    return {(side, a): table[f"{side}_{a}_deg"].to_numpy(float)
            for side in _SIDES for a in ANGLES}


def _still(phase: dict, duration_s: float, morphology: Morphology):
    """Torque series, corrective-unsigned pitch change (deg) and mean torque of a beat."""
    n1 = len(next(iter(phase.values())))
    t = np.linspace(0.0, duration_s, n1)
    wings = {side: tuple(phase[(side, a)] for a in ANGLES) for side in _SIDES}
    tau = still_body_pitch_torque(t, wings, morphology)
    dtheta = trapezoid((duration_s - t) * tau, t) / morphology.pitch_inertia_kg_m2
    return tau, float(np.degrees(dtheta)), float(trapezoid(tau, t) / duration_s)


def beat_still_torque(table, beats, fps: float, morphology: Morphology | None = None,
                      n: int = 400) -> np.ndarray:
    """Wingbeat-mean still-body pitch torque of every beat (N·m; NaN where a wing angle is
    missing over the beat).

    Parameters
    ----------
    table : pandas.DataFrame
        Kinematics table, one row per frame (docs/conventions.md columns).
    beats : Wingbeats
    fps : float
    """
    m = morphology or Morphology()
    angles = _angles_deg(table)
    out = np.full(len(beats), np.nan)
    for k, (a, b) in enumerate(zip(beats.start, beats.stop, strict=True)):
        ph = _beat_phase(angles, int(a), int(b), n)
        if ph is not None:
            out[k] = _still(ph, (b - a) / fps, m)[2]
    return out


def wing_angle_attribution(table, beats, fps: float, deflection_deg: float, *,
                           baseline_beat: int | None = None,
                           corrective_beat: int | None = None, window_ms: float = 80.0,
                           morphology: Morphology | None = None,
                           n: int = 400) -> Attribution:
    """The 8 combinations of stroke, deviation and wing pitch (see the module notes).

    Parameters
    ----------
    table : pandas.DataFrame
        Kinematics table, one row per frame (docs/conventions.md columns, degrees).
    beats : Wingbeats
        Its wingbeats (:func:`pipeline.analysis.wingbeats.find_wingbeats`), ``t_ms`` from the
        onset.
    fps : float
    deflection_deg : float
        Signed pitch deflection (+ nose up); the correction is against it.
    baseline_beat, corrective_beat : int, optional
        Beat indices to use instead of the automatic choice.
    window_ms : float
        The corrective beat is sought among beats starting 0 to this long after the onset.
    morphology : Morphology, optional
    n : int
        Phase-grid intervals per beat.

    Returns
    -------
    Attribution

    Raises
    ------
    ValueError
        No deflection, no whole beat with every wing angle before or after the onset, or a
        beat index out of range.
    """
    m = morphology or Morphology()
    if not np.isfinite(deflection_deg) or deflection_deg == 0:
        raise ValueError("no pitch deflection to correct")
    direction = -1 if deflection_deg > 0 else 1
    angles = _angles_deg(table)
    t_ms = np.asarray(beats.t_ms, float)
    stop_ms = t_ms + 1000.0 * (beats.stop - beats.start) / fps
    cache: dict[int, tuple] = {}

    def beat(k):
        if k not in cache:
            a, b = int(beats.start[k]), int(beats.stop[k])
            ph = _beat_phase(angles, a, b, n)
            cache[k] = (ph, None if ph is None else _still(ph, (b - a) / fps, m)[2])
        return cache[k]

    def pick(chosen, candidates, score, what):
        if chosen is not None:
            if not 0 <= chosen < len(beats):
                raise ValueError(f"{what} beat {chosen} is not one of the movie's "
                                 f"{len(beats)} wingbeats (0..{len(beats) - 1})")
            if beat(chosen)[0] is None:
                raise ValueError(f"{what} beat {chosen} lacks a wing angle in some frames")
            return chosen
        ok = [k for k in candidates if beat(k)[0] is not None]
        if not ok:
            raise ValueError(f"no {what} wingbeat with every wing angle measured")
        return min(ok, key=score)

    base = pick(baseline_beat, np.flatnonzero(stop_ms <= 0.0),
                lambda k: abs(beat(k)[1]), "non-manoeuvring")
    corr = pick(corrective_beat, np.flatnonzero((t_ms >= 0.0) & (t_ms <= window_ms)),
                lambda k: -direction * beat(k)[1], "corrective")
    ph_base, ph_corr = beat(base)[0], beat(corr)[0]
    duration = 0.5 * ((beats.stop[base] - beats.start[base])
                      + (beats.stop[corr] - beats.start[corr])) / fps
    raw = []
    for combo in _order():
        ph = {key: (ph_corr if key[1] in combo else ph_base)[key] for key in ph_base}
        _, dtheta, mean_tau = _still(ph, duration, m)
        raw.append((combo, direction * dtheta, mean_tau))
    none, full = raw[0][1], raw[-1][1]
    total = full - none
    scale = 100.0 / total if abs(total) > 1e-9 else float("nan")
    combos = tuple(Combination(c, d - none, tau * 1e9, (d - none) * scale)
                   for c, d, tau in raw)
    return Attribution(
        baseline_beat=int(base), baseline_t_ms=float(t_ms[base]), corrective_beat=int(corr),
        corrective_t_ms=float(t_ms[corr]), period_ms=duration * 1e3, direction=direction,
        correction_deg=float(total), combinations=combos)
