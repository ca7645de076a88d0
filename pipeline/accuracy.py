"""Accuracy of a kinematics table against the simulator's ``truth.csv``.

Used by the tests and by ``bench/reconstruction.py``. Errors are measured frame by frame
over the frames where both tables have the quantity (angles wrapped to (-180, 180]), and the
front stroke angle per wingbeat: the minimum stroke angle between successive front flips of
the true stroke.
"""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
from scipy.signal import argrelextrema

from hullrec.angles import body_rotation

from .tables import sweep_deg, wrap_deg

__all__ = ["ACCURACY_FLOORS", "MAX_PITCH_FOR_YAW_DEG", "accuracy", "front_stroke_per_beat",
           "large_errors", "separation"]

#: Yaw and roll are compared only where the true |pitch| is below this (gimbal lock at 90°).
MAX_PITCH_FOR_YAW_DEG = 75.0

#: The issue's floors (RMS): degrees, µm, and the largest share of frames with a wing NaN.
ACCURACY_FLOORS = {
    "body_pitch_deg": 1.0, "body_yaw_deg": 1.0, "body_roll_deg": 3.0, "position_um": 30.0,
    "stroke_deg": 2.0, "deviation_deg": 2.0, "wing_pitch_deg": 5.0, "phi_front_deg": 1.5,
    "wing_missing_fraction": 0.05,
}  # fmt: skip


def _rms(x) -> float:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if len(x) else float("nan")


def front_stroke_per_beat(stroke_deg: np.ndarray, beats: np.ndarray) -> np.ndarray:
    """Minimum of a stroke series within each beat ``[beats[k], beats[k+1])`` (NaN-aware; read
    in the range of the sweep, :func:`pipeline.tables.sweep_deg`, so that a stroke past 180°
    is not taken for the front-most)."""
    stroke_deg = sweep_deg(stroke_deg)
    out = np.full(len(beats) - 1, np.nan)
    for k, (a, b) in enumerate(itertools.pairwise(beats)):
        seg = stroke_deg[a:b]
        if np.isfinite(seg).sum() >= 0.8 * len(seg):
            out[k] = np.nanmin(seg)
    return out


def _body_frames(m: pd.DataFrame, t: pd.DataFrame):
    """Measured and true body frames ``(n, 3, 3)`` of two aligned tables, and the angle
    (degrees, shape (n,)) of the rotation between them."""
    angles = ["body_yaw_deg", "body_pitch_deg", "body_roll_deg"]
    r_m = body_rotation(*np.radians(m[angles].to_numpy()).T)
    r_t = body_rotation(*np.radians(t[angles].to_numpy()).T)
    cos = (np.trace(np.swapaxes(r_m, -1, -2) @ r_t, axis1=-2, axis2=-1) - 1) / 2
    return r_m, r_t, np.degrees(np.arccos(np.clip(cos, -1, 1)))


def accuracy(measured: pd.DataFrame, truth: pd.DataFrame) -> dict:
    """RMS errors of ``measured`` (a ``kinematics.csv`` table) against ``truth``.

    Returns
    -------
    dict
        ``position_um`` (3D RMS distance), ``body_yaw_deg``, ``body_pitch_deg``,
        ``body_roll_deg`` (yaw and roll over the ``yaw_roll_frames`` frames with true
        |pitch| < 75°), ``body_rotation_deg`` (RMS angle of the rotation between measured
        and true body frames, all frames), ``stroke_deg``, ``deviation_deg``,
        ``wing_pitch_deg`` (both wings pooled), per-wing entries ``left_stroke_deg``...,
        ``phi_front_deg`` (per wingbeat), ``reversed_fraction`` (share of the measured
        frames whose body axis points more than 90° from the true one: head and tail swapped),
        ``wing_missing_fraction`` (frames with a wing angle NaN, the worse wing) and
        ``n_frames``.
    """
    m = measured.set_index("frame")
    t = truth.set_index("frame").reindex(m.index)
    out: dict = {"n_frames": len(m)}
    d = m[["x_mm", "y_mm", "z_mm"]].to_numpy() - t[["x_mm", "y_mm", "z_mm"]].to_numpy()
    out["position_um"] = 1e3 * _rms(np.linalg.norm(d, axis=1))
    out["body_pitch_deg"] = _rms(wrap_deg(m["body_pitch_deg"] - t["body_pitch_deg"]))
    # yaw and roll are undefined at ±90° pitch and ill-conditioned near it
    defined = (np.abs(t["body_pitch_deg"]) < MAX_PITCH_FOR_YAW_DEG).to_numpy()
    for q in ("body_yaw_deg", "body_roll_deg"):
        out[q] = _rms(wrap_deg(m[q] - t[q])[defined])
    out["yaw_roll_frames"] = int(defined.sum())
    r_m, r_t, angle = _body_frames(m, t)
    out["body_rotation_deg"] = _rms(angle)
    # head and tail swapped: the measured long axis points backwards
    along = np.einsum("ni,ni->n", r_m[:, :, 0], r_t[:, :, 0])
    seen = np.isfinite(along)
    out["reversed_fraction"] = float(np.mean(along[seen] < 0)) if seen.any() else float("nan")
    pooled: dict = {"stroke": [], "deviation": [], "pitch": []}
    missing = []
    for side in ("left", "right"):
        for q in ("stroke", "deviation", "pitch"):
            e = wrap_deg(m[f"{side}_{q}_deg"] - t[f"{side}_{q}_deg"])
            out[f"{side}_{q}_deg"] = _rms(e)
            pooled[q].append(e)
        missing.append(float(np.mean(~np.isfinite(m[f"{side}_stroke_deg"].to_numpy())
                                     | ~np.isfinite(m[f"{side}_pitch_deg"].to_numpy()))))
    out["stroke_deg"] = _rms(np.concatenate(pooled["stroke"]))
    out["deviation_deg"] = _rms(np.concatenate(pooled["deviation"]))
    out["wing_pitch_deg"] = _rms(np.concatenate(pooled["pitch"]))
    out["wing_missing_fraction"] = max(missing)
    # front flips of the true stroke: local minima of the left stroke angle
    ts = sweep_deg(t["left_stroke_deg"].to_numpy())
    beats = argrelextrema(ts, np.less_equal, order=3)[0]
    beats = beats[(beats > 0) & (beats < len(ts) - 1)]
    errs = []
    if len(beats) >= 2:
        for side in ("left", "right"):
            true_front = front_stroke_per_beat(t[f"{side}_stroke_deg"].to_numpy(), beats)
            meas_front = front_stroke_per_beat(m[f"{side}_stroke_deg"].to_numpy(), beats)
            errs.append(meas_front - true_front)
    out["phi_front_deg"] = _rms(np.concatenate(errs)) if errs else float("nan")
    return out


def large_errors(measured: pd.DataFrame, truth: pd.DataFrame, *, body_deg: float = 5.0,
                 wing_deg: float = 10.0) -> pd.Series:
    """Per frame of ``measured`` (a ``kinematics.csv`` table), whether its error is large: the
    body frame more than ``body_deg`` from the true one, or a wing's stroke or deviation more
    than ``wing_deg`` off (NaN where the body was not measured). Indexed by ``frame``."""
    m = measured.set_index("frame")
    t = truth.set_index("frame").reindex(m.index)
    body = _body_frames(m, t)[2]
    wing = np.zeros(len(m))
    for side in ("left", "right"):
        for q in ("stroke", "deviation"):
            e = np.abs(np.asarray(wrap_deg(m[f"{side}_{q}_deg"] - t[f"{side}_{q}_deg"]), float))
            wing = np.fmax(wing, e)
    bad = (body > body_deg) | (wing > wing_deg)
    return pd.Series(np.where(np.isfinite(body), bad, np.nan), index=m.index)


def separation(scores: np.ndarray, bad: np.ndarray, threshold: float) -> dict:
    """How well per-frame scores (high = good) separate frames with large errors
    (``bad`` true) from the others: ``auc`` (probability that a bad frame scores below a good
    one, ties half), the median scores of each, and the share of each below ``threshold``."""
    scores, bad = np.asarray(scores, float), np.asarray(bad, float)
    ok = np.isfinite(scores) & np.isfinite(bad)
    s, b = scores[ok], bad[ok].astype(bool)
    out = {"frames": int(ok.sum()), "bad_frames": int(b.sum())}
    if b.any() and (~b).any():
        ranks = pd.Series(s).rank().to_numpy()  # average ranks for ties
        n_bad, n_good = int(b.sum()), int((~b).sum())
        u = ranks[~b].sum() - n_good * (n_good + 1) / 2  # good frames ranked above bad
        out.update(auc=float(u / (n_bad * n_good)), median_bad=float(np.median(s[b])),
                   median_good=float(np.median(s[~b])),
                   flagged_bad=float(np.mean(s[b] < threshold)),
                   flagged_good=float(np.mean(s[~b] < threshold)))
    return out
