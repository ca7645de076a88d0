"""File-level jobs of ``hullrec attribute`` and ``hullrec fit-sinusoid``: read the tables,
call the pure analyses, return their results (the command line prints them and draws the
figures)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import InputError
from .attribution import Attribution
from .sinusoid import SinusoidFit, fit_sinusoid, pitch_derivatives
from .summary import attribute_table

__all__ = ["WING_COLUMNS", "attribute_path", "read_csv", "sinusoid_file"]

#: Wing-quantity columns ``fit-sinusoid`` looks for, in this order, when none is named.
WING_COLUMNS = ("phi_front_deg", "stroke_amplitude_deg", "left_amplitude_deg")


def read_csv(path) -> pd.DataFrame:
    """A CSV table, or a one-line :class:`InputError` naming the file."""
    path = Path(path)
    try:
        return pd.read_csv(path)
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise InputError(f"{path}: a folder, not a CSV table") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        first = (str(exc).splitlines() or [""])[0]
        raise InputError(f"{path}: not a readable CSV ({first})") from None


def attribute_path(path, *, fps: float | None = None, onset_frame: int | None = None,
                   baseline_beat: int | None = None,
                   corrective_beat: int | None = None) -> tuple[Attribution, str]:
    """The wing-angle attribution of a movie's outputs or of a kinematics table.

    Parameters
    ----------
    path : path
        ``OUT/MOVIE`` (its ``kinematics.csv``; ``fps`` and ``onset_frame`` from its
        ``summary.json`` unless given) or a kinematics CSV (``fps`` and ``onset_frame``
        required).

    Returns
    -------
    attribution : Attribution
    name : str
        The movie's name, for titles.
    """
    path = Path(path)
    if path.is_dir():
        kin = path / "kinematics.csv"
        if not kin.is_file():
            raise InputError(f"{path}: no kinematics.csv here (run hullrec process first, or "
                             "give a kinematics table with --fps and --onset-frame)")
        if fps is None or onset_frame is None:
            try:
                s = json.loads((path / "summary.json").read_text())
            except FileNotFoundError:
                raise InputError(f"{path}: no summary.json to take fps and the onset frame "
                                 "from (give --fps and --onset-frame)") from None
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                raise InputError(f"{path / 'summary.json'}: unreadable ({exc})") from None
            fps = s.get("fps") if fps is None else fps
            onset_frame = s.get("onset_frame") if onset_frame is None else onset_frame
            if fps is None or onset_frame is None:
                raise InputError(f"{path / 'summary.json'}: no fps or onset_frame")
        name = path.name
    else:
        if fps is None or onset_frame is None:
            raise InputError(f"{path}: a kinematics table needs --fps and --onset-frame")
        kin, name = path, path.stem
    attribution, _ = attribute_table(read_csv(kin), float(fps), int(onset_frame),
                                     baseline_beat=baseline_beat,
                                     corrective_beat=corrective_beat, name=str(kin))
    return attribution, name


def sinusoid_file(path, *, time_column: str = "t_ms", pitch_column: str = "body_pitch_deg",
                  wing_column: str | None = None, controller: str | None = None,
                  delay_ms: float = 0.0, window_ms: float = 20.0) -> tuple[SinusoidFit, dict]:
    """Fit a tethered recording (:func:`pipeline.analysis.sinusoid.fit_sinusoid`).

    Parameters
    ----------
    path : path
        CSV with a time column (ms), a body-pitch column (deg) and a wing column (deg), e.g.
        the output of ``hullrec simulate --sine-deg``.
    wing_column : str, optional
        Default: the first of :data:`WING_COLUMNS` present.
    controller : str, optional
        Keep only the rows whose ``controller`` column has this value (needed when the
        table holds several flights).

    Returns
    -------
    fit : SinusoidFit
    data : dict
        Per row fitted: ``deflection``, ``rate``, ``acceleration``, ``wing`` and the PI
        ``prediction`` (arrays, for the figure).
    """
    name = str(path)
    table = read_csv(path)
    if controller is not None:
        if "controller" not in table:
            raise InputError(f"{name}: no controller column to select {controller!r} from")
        table = table[table["controller"].astype(str) == controller]
        if table.empty:
            raise InputError(f"{name}: no rows with controller {controller!r}")
    elif "controller" in table and table["controller"].nunique() > 1:
        kinds = ", ".join(map(str, table["controller"].unique()))
        raise InputError(f"{name}: several flights (controller {kinds}); choose one with "
                         "--controller")
    if wing_column is None:
        wing_column = next((c for c in WING_COLUMNS if c in table), None)
        if wing_column is None:
            raise InputError(f"{name}: no wing column ({', '.join(WING_COLUMNS)}); name one "
                             "with --wing-column")
    for col in (time_column, pitch_column, wing_column):
        if col not in table:
            raise InputError(f"{name}: no column {col!r}")
    cols = {}
    for col in (time_column, pitch_column, wing_column):
        v = pd.to_numeric(table[col], errors="coerce")
        bad = v.isna() & table[col].notna()
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0])
            raise InputError(f"{name}: {col} is not a number in row {row + 2}")
        cols[col] = v.to_numpy(float)
    t, p, w = cols[time_column], cols[pitch_column], cols[wing_column]
    keep = np.isfinite(t) & np.isfinite(p)
    t, p, w = t[keep], p[keep], w[keep]
    order = np.argsort(t, kind="stable")
    t, p, w = t[order], p[order], w[order]
    if len(t) > 1 and np.any(np.diff(t) == 0):
        raise InputError(f"{name}: repeated times in {time_column}")
    try:
        fit = fit_sinusoid(t, p, w, delay_ms=delay_ms, window_ms=window_ms)
    except ValueError as exc:
        raise InputError(f"{name}: {exc}") from None
    rate, accel = pitch_derivatives(t, p, window_ms)
    q = t - delay_ms
    use = np.isfinite(w) & (q >= t[0])
    d = np.interp(q[use], t, p) - fit.pitch_mean_deg
    r = np.interp(q[use], t, rate)
    data = {"deflection": d, "rate": r, "acceleration": np.interp(q[use], t, accel),
            "wing": w[use],
            "prediction": fit.K_i * d + fit.K_p_ms * r / 1e3 + fit.phi_mean_deg,
            "wing_column": wing_column}
    return fit, data
