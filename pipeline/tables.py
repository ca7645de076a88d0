"""The kinematics table of docs/conventions.md: column names, order, units and angle ranges."""

from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["KINEMATICS_COLUMNS", "WINGBEATS_COLUMNS", "kinematics_table", "sweep_deg",
           "wrap_deg"]

KINEMATICS_COLUMNS = (
    "frame", "t_ms", "x_mm", "y_mm", "z_mm",
    "body_yaw_deg", "body_pitch_deg", "body_roll_deg",
    "left_stroke_deg", "left_deviation_deg", "left_pitch_deg",
    "right_stroke_deg", "right_deviation_deg", "right_pitch_deg",
)  # fmt: skip

#: The columns every ``wingbeats.csv`` starts with (docs/conventions.md), in this order.
WINGBEATS_COLUMNS = (
    "beat", "t_ms", "phi_front_deg", "phi_back_deg", "delta_phi_front_deg", "body_pitch_deg",
    "body_pitch_rate_deg_s", "pitch_torque_nNm",
)  # fmt: skip


def wrap_deg(a) -> np.ndarray:
    """Wrap angles (deg) into (-180, 180]."""
    a = np.asarray(a, dtype=float)
    return 180.0 - np.mod(180.0 - a, 360.0)


def sweep_deg(a) -> np.ndarray:
    """Stroke angles (deg) into [-90, 270), the range of a wing's sweep: a wing beats between
    about sideways-forward and straight back (0 forward, 180 back), so that a stroke just past
    180° (in the files' range read as -179°) stays the back-most angle rather than becoming
    the front-most. Per value, so that no error is carried on (an unwrapped series would
    carry a wrong half-turn to every later frame)."""
    a = np.asarray(a, dtype=float)
    return np.mod(a + 90.0, 360.0) - 90.0


def kinematics_table(
    frame: np.ndarray,
    fps: float,
    onset_frame: int,
    position_mm: np.ndarray,
    body_rad: np.ndarray,
    left_rad: np.ndarray,
    right_rad: np.ndarray,
    extra: dict[str, np.ndarray] | None = None,
) -> pd.DataFrame:
    """Build a kinematics table in docs/conventions.md order, units and ranges.

    Parameters
    ----------
    frame : array_like of int, shape (n,)
        The cameras' frame numbers (0-based for a video; from the trigger, negative before
        it, for a ``.cine``; from the file names for an image folder).
    fps, onset_frame :
        ``t_ms = 1000 (frame - onset_frame) / fps`` (``onset_frame`` a frame number too).
    position_mm : array_like, shape (n, 3)
        Body centroid, gravity-aligned lab frame (mm).
    body_rad : array_like, shape (n, 3)
        Yaw, pitch, roll (radians).
    left_rad, right_rad : array_like, shape (n, 3)
        Stroke, deviation, pitch of each wing (radians).
    extra : dict, optional
        Further columns, appended after the standard ones.

    Returns
    -------
    pandas.DataFrame
        Yaw, stroke and wing pitch wrapped into (-180, 180]; NaN kept.
    """
    frame = np.asarray(frame, dtype=int)
    pos = np.asarray(position_mm, dtype=float)
    body = np.degrees(np.asarray(body_rad, dtype=float))
    left = np.degrees(np.asarray(left_rad, dtype=float))
    right = np.degrees(np.asarray(right_rad, dtype=float))
    cols = {
        "frame": frame,
        "t_ms": 1000.0 * (frame - onset_frame) / fps,
        "x_mm": pos[:, 0], "y_mm": pos[:, 1], "z_mm": pos[:, 2],
        "body_yaw_deg": wrap_deg(body[:, 0]),
        "body_pitch_deg": body[:, 1],
        "body_roll_deg": wrap_deg(body[:, 2]),
    }  # fmt: skip
    for side, a in (("left", left), ("right", right)):
        cols[f"{side}_stroke_deg"] = wrap_deg(a[:, 0])
        cols[f"{side}_deviation_deg"] = a[:, 1]
        cols[f"{side}_pitch_deg"] = wrap_deg(a[:, 2])
    df = pd.DataFrame(cols, columns=list(KINEMATICS_COLUMNS))
    for k, v in (extra or {}).items():
        df[k] = np.asarray(v)
    return df
