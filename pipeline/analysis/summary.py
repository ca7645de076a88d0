"""One movie's analysis: wingbeats table and summary (docs/conventions.md ``wingbeats.csv``,
``summary.json``)."""

from __future__ import annotations

import numbers

import numpy as np
import pandas as pd

from hullrec.morphology import Morphology

from ..errors import InputError
from ..tables import KINEMATICS_COLUMNS, WINGBEATS_COLUMNS, sweep_deg, wrap_deg
from .acceleration import peak_pitch_acceleration
from .attribution import wing_angle_attribution
from .control import fit_controller
from .models import back_flip_times, compare_controllers
from .timing import perturbation_timing
from .torque import quasi_steady_torque
from .wingbeats import find_wingbeats

__all__ = ["MIN_DEFLECTION_DEG", "analyze_file", "analyze_table", "attribute_table",
           "checked_table", "controller_inputs", "pitch_series", "window_mean", "window_rate",
           "write_analysis"]

#: Below this wingbeat-mean pitch deflection a movie counts as unperturbed (no controller).
MIN_DEFLECTION_DEG = 5.0



def _wingbeats(table, t: np.ndarray, name: str):
    """The wingbeats of a kinematics table; at least 3, else a one-line error naming it."""
    try:
        beats = find_wingbeats(t, table["left_stroke_deg"].to_numpy(float),
                               table["right_stroke_deg"].to_numpy(float))
    except ValueError as exc:
        raise InputError(f"{name}: {exc}") from None
    if len(beats) < 3:
        raise InputError(f"{name}: only {len(beats)} wingbeats found (need 3 or more)")
    return beats

def analyze_table(table: pd.DataFrame, fps: float, onset_frame: int, *,
                  morphology: Morphology | None = None, fit_window_ms: float = 80.0,
                  phi_front_sd_deg: float = 1.0,
                  name: str = "kinematics") -> tuple[pd.DataFrame, dict]:
    """Wingbeats, torque, timing and controller fit of one kinematics table.

    Parameters
    ----------
    table : pandas.DataFrame
        docs/conventions.md columns (``frame`` and the 12 DOF; ``t_ms`` is recomputed from
        ``fps`` and ``onset_frame``). A ``body_pitch_continuous_deg`` column, when present, is
        used for the pitch (it continues past ±90°).
    fps, onset_frame :
    fit_window_ms : float
        Wingbeats from 10 ms before to this long after the onset enter the controller fit.
    phi_front_sd_deg : float
        Measurement uncertainty of Δφ_front per wingbeat, for the confidence intervals
        (:func:`pipeline.analysis.control.fit_controller`).
    name : str
        For messages.

    Returns
    -------
    wingbeats : pandas.DataFrame
    summary : dict

    Raises
    ------
    InputError
        Missing columns, too few wingbeats.
    """
    table, gaps = checked_table(table, fps, onset_frame, name)
    t, pitch = pitch_series(table, fps, onset_frame)
    if np.isfinite(pitch).sum() < 8:
        raise InputError(f"{name}: too few frames with a body pitch")
    fin = np.isfinite(pitch)
    rate = np.full_like(pitch, np.nan)
    rate[fin] = np.gradient(pitch[fin], t[fin] / 1e3)
    beats = _wingbeats(table, t, name)
    torque = quasi_steady_torque(table, fps, morphology)[:, 1]
    m = morphology or Morphology()
    front = beats.phi_front["mean"]
    pre = beats.t_ms < 0
    base = np.nanmean(front[pre]) if np.isfinite(front[pre]).any() else front[0]
    dphi = front - base
    back = beats.phi_back["mean"]
    base_back = np.nanmean(back[pre]) if np.isfinite(back[pre]).any() else back[0]
    dphi_back = back - base_back

    # the beats' angles and their changes are taken in the sweep's range; the angles are
    # written in the files' range (-180, 180]
    wb = pd.DataFrame({
        "beat": np.arange(len(beats)),
        "t_ms": beats.t_ms,
        "phi_front_deg": wrap_deg(front),
        "phi_back_deg": wrap_deg(back),
        "delta_phi_front_deg": dphi,
        "body_pitch_deg": beats.means(pitch),
        "body_pitch_rate_deg_s": beats.means(rate),
        "pitch_torque_nNm": beats.means(torque) * 1e9,
        "pitch_acceleration_rad_s2": beats.means(torque) / m.pitch_inertia_kg_m2,
        "left_phi_front_deg": wrap_deg(beats.phi_front["left"]),
        "right_phi_front_deg": wrap_deg(beats.phi_front["right"]),
        "left_phi_back_deg": wrap_deg(beats.phi_back["left"]),
        "right_phi_back_deg": wrap_deg(beats.phi_back["right"]),
        "delta_phi_back_deg": dphi_back,
    })
    wb = wb[[*WINGBEATS_COLUMNS, *(c for c in wb.columns if c not in WINGBEATS_COLUMNS)]]
    timing = perturbation_timing(t, pitch, beats.t_ms, dphi)
    summary = {
        "fps": fps,
        "onset_frame": int(onset_frame),
        "frames_missing": gaps,
        "n_beats": len(beats),
        "pitch_ref_deg": timing.pitch_ref_deg,
        "phi_front_baseline_deg": float(base),
        "max_pitch_deflection_deg": timing.max_deflection_deg,
        "max_pitch_deflection_ms": timing.max_deflection_ms,
        "latency_ms": timing.latency_ms,
        "correction_time_ms": timing.correction_time_ms,
        "controller": None,
        "controller_p": None,
        "controller_i": None,
        "controller_reason": None,
        "phi_back_baseline_deg": float(base_back),
        "peak_acceleration": None,
        "controller_models": None,
        "attribution": None,
        "extras_reason": None,
    }
    if not np.isfinite(timing.max_deflection_deg) or \
            abs(timing.max_deflection_deg) < MIN_DEFLECTION_DEG:
        summary["controller_reason"] = (
            f"no perturbation: the pitch deflection ({timing.max_deflection_deg:.1f}°) is "
            f"below {MIN_DEFLECTION_DEG:g}°")
        summary["extras_reason"] = summary["controller_reason"]
        summary["latency_ms"] = summary["correction_time_ms"] = None
        return wb, summary
    use = (beats.t_ms >= -10.0) & (beats.t_ms <= fit_window_ms)
    # the controller sees the body's motion through one-wingbeat means (not the in-stroke
    # oscillation): the mean deflection and the mean rate over a beat centred on each time
    period = float(np.median(np.diff(beats.t_ms)))
    dtheta, mean_rate = controller_inputs(t, pitch, period, timing.pitch_ref_deg)
    summary["wingbeat_period_ms"] = period
    for key, kind in (("controller", "pi"), ("controller_p", "p"), ("controller_i", "i")):
        try:
            fit = fit_controller(beats.t_ms[use], dphi[use], t, dtheta, mean_rate, kind=kind,
                                 phi_front_sd_deg=phi_front_sd_deg)
            summary[key] = fit.to_dict()
        except ValueError as exc:
            summary["controller_reason"] = str(exc)
    summary.update(_extras(table, fps, t, pitch, beats, wb, timing, period, use, morphology))
    return wb, summary


def _extras(table, fps, t, pitch, beats, wb, timing, period, use, morphology) -> dict:
    """The analyses after the controller fit: peak corrective acceleration (Fig. 5a-b), the
    controller model comparison and the wing-angle attribution (Fig. 4); each ``None`` with
    its reason in ``extras_reason`` when it cannot be made."""
    out, reasons = {}, []
    deflection = timing.max_deflection_deg
    try:
        out["peak_acceleration"] = peak_pitch_acceleration(
            t, window_mean(t, pitch, period), deflection, beats.t_ms,
            wb["delta_phi_front_deg"].to_numpy(), wb["delta_phi_back_deg"].to_numpy(),
            period).to_dict()
    except ValueError as exc:
        reasons.append(f"peak acceleration: {exc}")
    dtheta, rate = controller_inputs(t, pitch, period, timing.pitch_ref_deg)
    try:
        both = sweep_deg(table[["left_stroke_deg", "right_stroke_deg"]].to_numpy(float))
        n_fin = np.isfinite(both).sum(1)
        stroke = np.where(n_fin > 0, np.nansum(both, 1) / np.maximum(n_fin, 1), np.nan)
        out["controller_models"] = compare_controllers(
            beats.t_ms[use], wb["delta_phi_front_deg"].to_numpy()[use], t, dtheta, rate,
            window_rate(t, rate, period), raw_delta_pitch_deg=pitch - timing.pitch_ref_deg,
            back_flip_ms=back_flip_times(t, stroke, beats.start, beats.stop)[use]).to_dict()
    except ValueError as exc:
        reasons.append(f"controller models: {exc}")
    try:
        out["attribution"] = wing_angle_attribution(table, beats, fps, deflection,
                                                    morphology=morphology).to_dict()
    except ValueError as exc:
        reasons.append(f"attribution: {exc}")
    out["extras_reason"] = "; ".join(reasons) or None
    return out


def attribute_table(table: pd.DataFrame, fps: float, onset_frame: int, *,
                    baseline_beat: int | None = None, corrective_beat: int | None = None,
                    morphology: Morphology | None = None, name: str = "kinematics"):
    """The wing-angle attribution (Fig. 4) of one kinematics table, with beats optionally
    chosen by the user.

    Returns
    -------
    attribution : Attribution
    wingbeats : Wingbeats

    Raises
    ------
    InputError
        A bad table, too few wingbeats, no deflection, or a beat that cannot be used.
    """
    table, _ = checked_table(table, fps, onset_frame, name)
    t, pitch = pitch_series(table, fps, onset_frame)
    if np.isfinite(pitch).sum() < 8:
        raise InputError(f"{name}: too few frames with a body pitch")
    beats = _wingbeats(table, t, name)
    front = beats.phi_front["mean"]
    pre = beats.t_ms < 0
    base = np.nanmean(front[pre]) if np.isfinite(front[pre]).any() else front[0]
    timing = perturbation_timing(t, pitch, beats.t_ms, front - base)
    if not abs(timing.max_deflection_deg) >= MIN_DEFLECTION_DEG:
        raise InputError(f"{name}: no perturbation to correct (the pitch deflection, "
                         f"{timing.max_deflection_deg:.1f}°, is below {MIN_DEFLECTION_DEG:g}°)")
    try:
        return wing_angle_attribution(table, beats, fps, timing.max_deflection_deg,
                                      baseline_beat=baseline_beat,
                                      corrective_beat=corrective_beat,
                                      morphology=morphology), beats
    except ValueError as exc:
        raise InputError(f"{name}: {exc}") from None


def _listing(values, k: int = 5) -> str:
    values = list(values)
    return ", ".join(map(str, values[:k])) + (f" ... ({len(values)} in all)"
                                              if len(values) > k else "")


def checked_table(table: pd.DataFrame, fps: float, onset_frame: int,
                  name: str = "kinematics") -> tuple[pd.DataFrame, int]:
    """A kinematics table made safe to analyse: every number checked, rows sorted by frame.

    Frames missing from the table's range become rows of NaN (so that every later step sees
    evenly spaced frames); their number is returned and reported in ``summary.json``
    (``frames_missing``).

    Returns
    -------
    table : pandas.DataFrame
        One row per frame from the first to the last, in order.
    missing : int

    Raises
    ------
    InputError
        A bad ``fps`` or ``onset_frame``, a missing or non-numeric column, an infinite value,
        a frame number that is not a whole number, duplicate frames, or an onset outside the
        table's frames. The message names the table and what is wrong.
    """
    if isinstance(fps, bool) or not isinstance(fps, numbers.Real) or not np.isfinite(fps) \
            or fps <= 0:
        raise InputError(f"{name}: fps must be a finite positive number, got {fps!r}")
    if isinstance(onset_frame, bool) or not float(onset_frame).is_integer():
        raise InputError(f"{name}: the onset frame must be a whole number, got {onset_frame!r}")
    missing = [c for c in KINEMATICS_COLUMNS if c != "t_ms" and c not in table.columns]
    if missing:
        raise InputError(f"{name}: missing column(s) {', '.join(missing)}")
    if table.empty:
        raise InputError(f"{name}: no rows")
    numeric = [c for c in KINEMATICS_COLUMNS if c != "t_ms"]
    if "body_pitch_continuous_deg" in table:
        numeric.append("body_pitch_continuous_deg")
    out = table.copy()
    for col in numeric:
        values = pd.to_numeric(out[col], errors="coerce")
        bad = values.isna() & out[col].notna()
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0])
            raise InputError(f"{name}: {col} is not a number in row {row + 2} "
                             f"({out[col].iloc[row]!r})")
        if np.isinf(values.to_numpy(float)).any():
            row = int(np.flatnonzero(np.isinf(values.to_numpy(float)))[0])
            raise InputError(f"{name}: {col} is infinite in row {row + 2}")
        out[col] = values.astype(float)
    frame = out["frame"].to_numpy(float)
    if not np.isfinite(frame).all() or not np.all(frame == np.round(frame)):
        row = int(np.flatnonzero(~np.isfinite(frame) | (frame != np.round(frame)))[0])
        raise InputError(f"{name}: frame must be a whole number in every row (row {row + 2}: "
                         f"{out['frame'].iloc[row]})")
    out["frame"] = frame.astype(np.int64)
    dup = np.unique(out["frame"][out["frame"].duplicated()])
    if len(dup):
        raise InputError(f"{name}: duplicate frame(s) {_listing(dup)}")
    out = out.sort_values("frame", kind="stable").reset_index(drop=True)
    first, last = int(out["frame"].iloc[0]), int(out["frame"].iloc[-1])
    if not first <= onset_frame <= last:
        raise InputError(f"{name}: the onset frame {int(onset_frame)} is outside the table's "
                         f"frames {first}..{last}")
    n_missing = (last - first + 1) - len(out)
    if n_missing > 10 * len(out):  # a typo in a frame number, not frames a tracker lost
        raise InputError(f"{name}: frames {first}..{last} for {len(out)} rows: most frame "
                         "numbers are missing (a wrong frame number?)")
    if n_missing:
        out = out.set_index("frame").reindex(range(first, last + 1)).rename_axis(
            "frame").reset_index()
    return out, int(n_missing)


def pitch_series(table: pd.DataFrame, fps: float, onset_frame: int):
    """Time (ms from the onset) and body pitch (deg) of a kinematics table.

    ``body_pitch_continuous_deg`` (past ±90°, as the simulator writes it) when present.
    """
    t = 1000.0 * (table["frame"].to_numpy() - onset_frame) / fps
    col = "body_pitch_continuous_deg" if "body_pitch_continuous_deg" in table else \
        "body_pitch_deg"
    return t, table[col].to_numpy(float)


def controller_inputs(t_ms, pitch_deg, period_ms: float, pitch_ref_deg: float):
    """The controller's inputs: one-wingbeat means of the pitch deflection (deg) and rate
    (deg/s), centred on each time."""
    return (window_mean(t_ms, pitch_deg, period_ms) - pitch_ref_deg,
            window_rate(t_ms, pitch_deg, period_ms))


def _windows(t_ms, x, width_ms: float):
    """Finite samples of ``x``, each time's window ends, and which windows lie inside them."""
    t = np.asarray(t_ms, float)
    x = np.asarray(x, float)
    fin = np.isfinite(x)
    tf, xf = t[fin], x[fin]
    lo, hi = t - width_ms / 2, t + width_ms / 2
    inside = (lo >= tf[0]) & (hi <= tf[-1]) if len(tf) >= 2 else np.zeros(len(t), bool)
    return tf, xf, lo[inside], hi[inside], inside


def window_mean(t_ms: np.ndarray, x: np.ndarray, width_ms: float) -> np.ndarray:
    """Mean of ``x`` over a window of ``width_ms`` centred on each time (NaN near the ends).

    Trapezoidal integral of the finite samples; ``t_ms`` increasing, shape (n,).
    """
    tf, xf, lo, hi, inside = _windows(t_ms, x, width_ms)
    out = np.full(len(inside), np.nan)
    if inside.any():
        c = np.concatenate([[0.0], np.cumsum(0.5 * (xf[1:] + xf[:-1]) * np.diff(tf))])
        out[inside] = (np.interp(hi, tf, c) - np.interp(lo, tf, c)) / width_ms
    return out


def window_rate(t_ms: np.ndarray, x: np.ndarray, width_ms: float) -> np.ndarray:
    """Mean rate of ``x`` (per second) over a window of ``width_ms`` centred on each time."""
    tf, xf, lo, hi, inside = _windows(t_ms, x, width_ms)
    out = np.full(len(inside), np.nan)
    if inside.any():
        out[inside] = (np.interp(hi, tf, xf) - np.interp(lo, tf, xf)) / (width_ms * 1e-3)
    return out


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, float | np.floating):
        return None if not np.isfinite(x) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    return x


def analyze_file(path, out_dir, *, fps: float, onset_frame: int,
                 morphology: Morphology | None = None) -> dict:
    """Analyse a kinematics CSV into ``OUT_DIR/wingbeats.csv`` and ``OUT_DIR/summary.json``.

    Both files are written atomically, and only when the analysis succeeded.
    """
    from pathlib import Path

    path = Path(path)
    try:
        table = pd.read_csv(path)
    except FileNotFoundError:
        raise InputError(f"{path}: kinematics file not found") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not a readable CSV ({exc})") from None
    wb, summary = analyze_table(table, fps, onset_frame, morphology=morphology,
                                name=str(path))
    return write_analysis(out_dir, wb, {"kinematics": str(path), **summary})


def write_analysis(out_dir, wingbeats: pd.DataFrame, summary: dict) -> dict:
    """Write ``wingbeats.csv`` and ``summary.json`` atomically; returns the JSON-ready summary."""
    import json
    from pathlib import Path

    from calibration.io import atomic_write_text

    summary = _jsonable(summary)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "wingbeats.csv", wingbeats.to_csv(index=False, float_format="%.6g"))
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary
