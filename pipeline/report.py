"""Figures and tables of results: one movie (``report.png``) and a batch of movies.

One movie (from ``OUT/MOVIE/kinematics.csv``, ``wingbeats.csv`` and ``summary.json``): body
pitch, roll and yaw (the paper's Fig. 1d–f), stroke, deviation and wing pitch of both wings
and the pitch torque with its wingbeat means (Fig. 2), and Δφ_front per wingbeat with the
fitted controller and its P and I parts (Fig. 6b).

A batch (every ``OUT/*/summary.json``): ``OUT/experiment_summary.csv`` (one row per movie:
deflection, latency, correction time, gains with their intervals; then mean and SD rows) and
``OUT/experiment_summary.png``: maximum corrective pitch acceleration against Δφ_front with
the quasi-steady model line (Fig. 5a), the latency histogram with the mean ΔT ± SD band
(Fig. 5c), correction time against deflection with its R² (Fig. 5d).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pandas as pd

from calibration.io import atomic_write_bytes

from .analysis.control import controller_response
from .analysis.summary import controller_inputs, pitch_series
from .analysis.torque import quasi_steady_torque
from .errors import InputError

__all__ = ["experiment_table", "movie_output_dirs", "plot_experiment", "plot_movie",
           "write_experiment_report", "write_movie_report"]

log = logging.getLogger(__name__)

_SIDES = (("left", "tab:blue"), ("right", "tab:red"))


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    atomic_write_bytes(path, buf.getvalue())
    return path


def _pulse(ax, pulse_ms):
    if pulse_ms:
        ax.axvspan(0.0, pulse_ms, color="gold", alpha=0.35, lw=0, zorder=0)


def plot_movie(kinematics: pd.DataFrame, wingbeats: pd.DataFrame, summary: dict, *,
               pulse_ms: float | None = None, title: str = ""):
    """The one-movie figure (see the module notes); returns a matplotlib Figure.

    Parameters
    ----------
    kinematics : pandas.DataFrame
        A ``kinematics.csv`` table (degrees, mm).
    wingbeats, summary :
        ``wingbeats.csv`` and ``summary.json`` of the same movie (``fps`` and
        ``onset_frame`` are read from the summary).
    pulse_ms : float, optional
        Duration of the perturbation, shaded from t = 0.
    """
    plt = _pyplot()
    fps, onset = float(summary["fps"]), int(summary["onset_frame"])
    t, pitch = pitch_series(kinematics, fps, onset)
    fig, ax = plt.subplots(4, 2, figsize=(11, 10), sharex=True)
    body = [(pitch, "body pitch θ (deg)"), (kinematics["body_roll_deg"], "body roll ψ (deg)"),
            (np.unwrap(np.radians(kinematics["body_yaw_deg"].to_numpy(float))) * 180 / np.pi,
             "body yaw φ (deg)")]
    for a, (y, label) in zip(ax[:3, 0], body, strict=True):
        a.plot(t, y, color="k", lw=1)
        a.set_ylabel(label)
    wing = (("stroke", "stroke φ_w (deg)"), ("deviation", "deviation θ_w (deg)"),
            ("pitch", "wing pitch η_w (deg)"))
    for a, (q, label) in zip(ax[:3, 1], wing, strict=True):
        for side, colour in _SIDES:
            a.plot(t, kinematics[f"{side}_{q}_deg"], color=colour, lw=0.8, label=side)
        a.set_ylabel(label)
    ax[0, 1].legend(loc="upper right", fontsize=8)
    if len(wingbeats):
        ax[0, 1].plot(wingbeats["t_ms"], wingbeats["phi_front_deg"], "o", color="tab:orange",
                      ms=3, label="φ_front")
    # pitch torque: per frame and wingbeat means
    a = ax[3, 0]
    torque = quasi_steady_torque(kinematics, fps)[:, 1] * 1e9
    a.plot(t, torque, color="0.6", lw=0.6, label="per frame")
    period = summary.get("wingbeat_period_ms") or (
        float(np.median(np.diff(wingbeats["t_ms"]))) if len(wingbeats) > 1 else 0.0)
    if len(wingbeats):
        a.plot(wingbeats["t_ms"] + period / 2, wingbeats["pitch_torque_nNm"], "o-",
               color="k", ms=3, lw=1, label="wingbeat mean")
    a.axhline(0, color="0.3", lw=0.5)
    a.set_ylabel("pitch torque (nN·m)")
    a.set_xlabel("time (ms)")
    a.legend(loc="upper right", fontsize=8)
    # Δφ_front and the controller
    a = ax[3, 1]
    if len(wingbeats):
        a.plot(wingbeats["t_ms"], wingbeats["delta_phi_front_deg"], "o", color="tab:orange",
               ms=4, label="measured Δφ_front")
    fit = summary.get("controller")
    if fit is not None and period > 0:
        dtheta, rate = controller_inputs(t, pitch, period, summary["pitch_ref_deg"])
        total, p_part, i_part = controller_response(fit, t, dtheta, rate)
        a.plot(t, total, color="tab:blue", lw=1.5,
               label=f"PI: K_i {fit['K_i']:.2f}, K_p {fit['K_p_ms']:.1f} ms, "
                     f"ΔT {fit['delta_T_ms']:.1f} ms")
        a.plot(t, p_part, color="0.4", lw=1, label="P part")
        a.plot(t, i_part, color="tab:brown", lw=1, ls="--", label="I part")
    elif summary.get("controller_reason"):
        a.text(0.02, 0.9, summary["controller_reason"], transform=a.transAxes, fontsize=8)
    a.axhline(0, color="0.3", lw=0.5)
    a.set_ylabel("Δφ_front (deg)")
    a.set_xlabel("time (ms)")
    if a.get_legend_handles_labels()[0]:
        a.legend(loc="upper right", fontsize=7)
    for a in ax.flat:
        _pulse(a, pulse_ms)
        a.grid(alpha=0.3)

    def fmt(key, unit):
        v = summary.get(key)
        return "–" if v is None else f"{v:.1f}{unit}"

    fig.suptitle(f"{title}   max deflection {fmt('max_pitch_deflection_deg', '°')}, latency "
                 f"{fmt('latency_ms', ' ms')}, correction time "
                 f"{fmt('correction_time_ms', ' ms')}", fontsize=11)
    fig.tight_layout()
    return fig


def _read_movie_outputs(out_dir: Path):
    try:
        kin = pd.read_csv(out_dir / "kinematics.csv")
        wb = pd.read_csv(out_dir / "wingbeats.csv")
        summary = json.loads((out_dir / "summary.json").read_text())
    except FileNotFoundError as exc:
        raise InputError(f"{out_dir}: {Path(exc.filename).name} not found (run hullrec "
                         f"process or hullrec analyze first)") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, json.JSONDecodeError) as exc:
        raise InputError(f"{out_dir}: unreadable output ({exc})") from None
    return kin, wb, summary


def write_movie_report(out_dir: str | Path, *, pulse_ms: float | None = None,
                       title: str | None = None) -> Path:
    """``OUT_DIR/report.png`` from the movie's ``kinematics.csv``, ``wingbeats.csv`` and
    ``summary.json`` (the pulse duration from ``summary.json`` when not given; the title
    the folder's name unless given)."""
    out_dir = Path(out_dir)
    kin, wb, summary = _read_movie_outputs(out_dir)
    if pulse_ms is None:
        pulse_ms = summary.get("pulse_ms")
    fig = plot_movie(kin, wb, summary, pulse_ms=pulse_ms, title=title or out_dir.name)
    try:
        return _save(fig, out_dir / "report.png")
    finally:
        _pyplot().close(fig)


_GAINS = ("K_i", "K_p_ms", "delta_T_ms")


def _corrective_peak(wb: pd.DataFrame, deflection: float | None):
    """(Δφ_front, acceleration) of the wingbeat after onset with the largest corrective
    pitch acceleration (opposite in sign to the deflection)."""
    if deflection is None or not len(wb):
        return np.nan, np.nan
    after = wb[(wb["t_ms"] >= 0) & np.isfinite(wb["pitch_acceleration_rad_s2"])]
    if not len(after):
        return np.nan, np.nan
    k = int(np.argmax(-np.sign(deflection) * after["pitch_acceleration_rad_s2"].to_numpy()))
    row = after.iloc[k]
    return float(row["delta_phi_front_deg"]), float(row["pitch_acceleration_rad_s2"])


def movie_output_dirs(out_root: str | Path) -> list[Path]:
    """The movies' output folders under ``out_root`` (those with a ``summary.json``; hidden
    folders, such as a movie's outputs still being written, are left out), sorted."""
    return sorted(p.parent for p in Path(out_root).glob("*/summary.json")
                  if not p.parent.name.startswith("."))


def experiment_table(out_root: str | Path) -> pd.DataFrame:
    """One row per movie output under ``out_root`` that has a ``summary.json``.

    Columns: ``movie``, ``max_pitch_deflection_deg``, ``latency_ms``, ``correction_time_ms``,
    each gain with ``_lo`` / ``_hi`` interval ends, ``rms_deg``, ``n_beats``, and the peak
    corrective ``delta_phi_front_deg`` / ``pitch_acceleration_rad_s2`` (Fig. 5a).
    """
    rows = []
    for path in (d / "summary.json" for d in movie_output_dirs(out_root)):
        try:
            s = json.loads(path.read_text())
            wb = pd.read_csv(path.parent / "wingbeats.csv")
        except (OSError, json.JSONDecodeError, pd.errors.ParserError,
                pd.errors.EmptyDataError) as exc:
            log.warning("%s: skipped in the experiment summary (%s)", path.parent, exc)
            continue
        row = {"movie": path.parent.name}
        for k in ("max_pitch_deflection_deg", "latency_ms", "correction_time_ms"):
            row[k] = s.get(k)
        c = s.get("controller") or {}
        for g in _GAINS:
            row[g] = c.get(g)
            lo, hi = c.get(f"{g}_ci") or (None, None)
            row[f"{g}_lo"], row[f"{g}_hi"] = lo, hi
        row["rms_deg"], row["n_beats"] = c.get("rms_deg"), c.get("n_beats")
        row["delta_phi_front_deg"], row["pitch_acceleration_rad_s2"] = _corrective_peak(
            wb, s.get("max_pitch_deflection_deg"))
        rows.append(row)
    return pd.DataFrame(rows).astype({"movie": str}) if rows else pd.DataFrame()


def _with_mean_sd(table: pd.DataFrame) -> pd.DataFrame:
    num = table.drop(columns="movie").apply(pd.to_numeric, errors="coerce")
    extra = pd.DataFrame([{"movie": "mean", **num.mean().to_dict()},
                          {"movie": "sd", **num.std(ddof=1).to_dict()}])
    return pd.concat([table, extra], ignore_index=True)


def _model_line(dphi: np.ndarray) -> np.ndarray:
    """Wingbeat-mean pitch acceleration of the reference fly at 45° for each Δφ_front."""
    from dataclasses import replace

    from hullrec.morphology import Morphology

    from .sim.dynamics import WingStroke, mean_pitch_acceleration, trim

    m = Morphology()
    stroke = WingStroke()
    tr = trim(stroke, m)
    stroke = replace(stroke, phi_front_deg=tr.phi_front_deg, phi_back_deg=tr.phi_back_deg)
    return mean_pitch_acceleration(stroke, m, tr.phi_front_deg + dphi)


def plot_experiment(table: pd.DataFrame):
    """The batch figure (Fig. 5a, c, d) of :func:`experiment_table`'s rows."""
    plt = _pyplot()
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
    num = table.apply(pd.to_numeric, errors="coerce")
    # (a) corrective acceleration against Δφ_front, with the model line
    a = ax[0]
    x, y = num["delta_phi_front_deg"], num["pitch_acceleration_rad_s2"]
    a.plot(x, y / 1e3, "o", color="tab:blue", label="movies")
    span = np.nanmax(np.abs(x)) if np.isfinite(x).any() else 10.0
    grid = np.linspace(-1.2 * span, 1.2 * span, 25)
    a.plot(grid, _model_line(grid) / 1e3, color="0.5", lw=2, label="quasi-steady model")
    a.set_xlabel("Δφ_front (deg)")
    a.set_ylabel("max corrective pitch acceleration (10³ rad/s²)")
    a.legend(fontsize=8)
    # (c) latency histogram, ΔT mean ± SD band
    a = ax[1]
    lat = num["latency_ms"].dropna()
    if len(lat):
        a.hist(lat, bins=max(3, min(12, len(lat))), color="tab:blue", edgecolor="k")
    dt = num["delta_T_ms"].dropna()
    if len(dt):
        sd = dt.std(ddof=1) if len(dt) > 1 else 0.0
        a.axvspan(dt.mean() - sd, dt.mean() + sd, color="tab:orange", alpha=0.3,
                  label=f"ΔT {dt.mean():.1f} ± {sd:.1f} ms")
        a.legend(fontsize=8)
    a.set_xlabel("latency (ms)")
    a.set_ylabel("movies")
    # (d) correction time against deflection
    a = ax[2]
    dx, ct = num["max_pitch_deflection_deg"].abs(), num["correction_time_ms"]
    ok = np.isfinite(dx) & np.isfinite(ct)
    a.plot(dx[ok], ct[ok], "o", color="tab:blue")
    if ok.sum() >= 3:
        r2 = np.corrcoef(dx[ok], ct[ok])[0, 1] ** 2
        m, sd = ct[ok].mean(), ct[ok].std(ddof=1)
        a.axhline(m, color="k", lw=1)
        a.axhline(m - sd, color="k", lw=1, ls="--")
        a.axhline(m + sd, color="k", lw=1, ls="--")
        a.set_title(f"R² = {r2:.2f}", fontsize=10)
    a.set_xlabel("|max pitch deflection| (deg)")
    a.set_ylabel("correction time (ms)")
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def write_experiment_report(out_root: str | Path) -> tuple[Path, Path] | None:
    """``OUT/experiment_summary.csv`` and ``.png`` over every analysed movie under ``out_root``
    (None when there is none)."""
    from calibration.io import atomic_write_text

    out_root = Path(out_root)
    table = experiment_table(out_root)
    if table.empty:
        return None
    csv = out_root / "experiment_summary.csv"
    atomic_write_text(csv, _with_mean_sd(table).to_csv(index=False, float_format="%.6g"))
    fig = plot_experiment(table)
    try:
        png = _save(fig, out_root / "experiment_summary.png")
    finally:
        _pyplot().close(fig)
    return csv, png
