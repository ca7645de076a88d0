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
from .analysis.models import MODELS
from .analysis.summary import controller_inputs, pitch_series
from .analysis.torque import quasi_steady_torque
from .errors import InputError

__all__ = ["MODEL_NAMES", "experiment_table", "fig5_statistics", "model_population",
           "movie_output_dirs", "plot_attribution", "plot_experiment",
           "plot_movie", "plot_torque_and_stroke", "write_attribution_figure",
           "write_experiment_report", "write_movie_report", "write_sinusoid_figure",
           "write_tethered_figure"]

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
    fig = plt.figure(figsize=(16, 10))
    grid = fig.add_gridspec(4, 3)
    ax = np.empty((4, 2), dtype=object)
    first = None
    for i in range(4):
        for j in range(2):
            ax[i, j] = fig.add_subplot(grid[i, j], sharex=first)
            first = first or ax[i, j]
    fig3 = [fig.add_subplot(grid[0, 2], sharex=first), fig.add_subplot(grid[1, 2], sharex=first)]
    fig4 = fig.add_subplot(grid[2:, 2])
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
    # Fig. 3: wingbeat-mean torque and -Δφ_front on one axis, body pitch below
    plot_torque_and_stroke(fig3[0], fig3[1], t, pitch, wingbeats, period)
    # Fig. 4: which wing angle corrects
    plot_attribution(fig4, summary.get("attribution"),
                     reason=summary.get("extras_reason") or summary.get("controller_reason"))
    for a in [*ax.flat, *fig3]:
        _pulse(a, pulse_ms)
        a.grid(alpha=0.3)
    for a in ax[:3].flat:
        a.tick_params(labelbottom=False)

    def fmt(key, unit):
        v = summary.get(key)
        return "–" if v is None else f"{v:.1f}{unit}"

    fig.suptitle(f"{title}   max deflection {fmt('max_pitch_deflection_deg', '°')}, latency "
                 f"{fmt('latency_ms', ' ms')}, correction time "
                 f"{fmt('correction_time_ms', ' ms')}", fontsize=11)
    fig.tight_layout()
    return fig


def plot_torque_and_stroke(ax_top, ax_bottom, t_ms, pitch_deg, wingbeats: pd.DataFrame,
                           period_ms: float) -> None:
    """The paper's Fig. 3 on two axes: wingbeat-mean pitch torque (black, at each beat's
    middle) and −Δφ_front (orange, at each front flip, on a second scale) against time; body
    pitch (red) below."""
    if len(wingbeats):
        ax_top.plot(wingbeats["t_ms"] + period_ms / 2, wingbeats["pitch_torque_nNm"], "-",
                    color="k", lw=1.5, label="wingbeat-mean torque")
        ax_top.axhline(0, color="0.3", lw=0.5)
        twin = ax_top.twinx()
        twin.plot(wingbeats["t_ms"], -wingbeats["delta_phi_front_deg"], "o",
                  color="tab:orange", ms=4, label="−Δφ_front")
        twin.set_ylabel("−Δφ_front (deg)", color="tab:orange")
        lo, hi = ax_top.get_ylim()
        big = max(abs(lo), abs(hi), 1e-9)
        ax_top.set_ylim(-big, big)
        tl, th = twin.get_ylim()
        tb = max(abs(tl), abs(th), 1e-9)
        twin.set_ylim(-tb, tb)  # both zero lines level
    ax_top.set_ylabel("pitch torque (nN·m)")
    ax_top.set_title("torque against front stroke (Fig. 3)", fontsize=9)
    ax_bottom.plot(t_ms, pitch_deg, color="tab:red", lw=1)
    ax_bottom.set_ylabel("body pitch θ (deg)")
    ax_bottom.set_xlabel("time (ms)")


_COMBO_COLOURS = {"stroke": "tab:red", "deviation": "tab:green", "pitch": "tab:blue"}


def plot_attribution(ax, attribution: dict | None, *, reason: str | None = None) -> None:
    """The paper's Fig. 4 as bars: each combination's share (%) of the all-corrective body
    pitch change; bars with the corrective stroke in red."""
    ax.set_title("which wing angle corrects (Fig. 4)", fontsize=9)
    if not attribution:
        ax.text(0.03, 0.5, f"attribution: {reason or 'not computed'}", fontsize=7,
                transform=ax.transAxes, wrap=True)
        ax.set_axis_off()
        return
    combos = attribution["combinations"]
    labels = [c["label"].replace("+", "\n+") for c in combos]
    shares = [np.nan if c["share_pct"] is None else c["share_pct"] for c in combos]
    colours = ["tab:red" if "stroke" in c["corrective"] else "0.6" for c in combos]
    ax.bar(range(len(combos)), shares, color=colours, edgecolor="k")
    for k, v in enumerate(shares):
        if np.isfinite(v):
            ax.text(k, v + (2 if v >= 0 else -2), f"{v:.0f}", ha="center",
                    va="bottom" if v >= 0 else "top", fontsize=7)
    fin = [v for v in shares if np.isfinite(v)] or [0.0]
    ax.set_ylim(min(-10.0, min(fin) - 15), max(125.0, max(fin) + 25))
    ax.axhline(100, color="k", lw=0.8, ls="--")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xticks(range(len(combos)), labels, fontsize=6.5)
    ax.set_ylabel("share of the correction (%)")
    ax.text(0.02, 0.97, f"corrective angles (red: stroke among them); beats "
                        f"{attribution['baseline_beat']} (t {attribution['baseline_t_ms']:.1f} ms)"
                        f" and {attribution['corrective_beat']} "
                        f"(t {attribution['corrective_t_ms']:.1f} ms); "
                        f"all: {attribution['correction_deg']:.2f}° per beat",
            transform=ax.transAxes, fontsize=7, va="top")


def write_attribution_figure(attribution: dict, path: str | Path, title: str = "") -> Path:
    """Fig. 4 of one movie alone, written atomically."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    plot_attribution(ax, attribution)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    try:
        return _save(fig, Path(path))
    finally:
        plt.close(fig)


def write_tethered_figure(results: dict, path: str | Path) -> Path:
    """Body pitch and φ_front of tethered flights (``hullrec simulate --sine-deg``)."""
    plt = _pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for kind, r in results.items():
        ax[1].plot(r.t * 1e3, r.phi_front, lw=1, label=kind.upper())
    some = next(iter(results.values()))
    ax[0].plot(some.t * 1e3, np.degrees(some.pitch), color="k", lw=1)
    ax[0].set_ylabel("imposed body pitch (deg)")
    ax[1].set_ylabel("φ_front (deg)")
    ax[1].set_xlabel("time (ms)")
    ax[1].legend(loc="upper right", fontsize=8)
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    try:
        return _save(fig, Path(path))
    finally:
        plt.close(fig)


def write_sinusoid_figure(data: dict, fit: dict, path: str | Path, title: str = "") -> Path:
    """The supplement's figures for a tethered fit: Φ against Δθ, θ̇ and θ̈, data and the PI
    prediction (black).

    ``data``: arrays ``deflection`` (deg), ``rate`` (deg/s), ``acceleration`` (deg/s²),
    ``wing`` (deg) and ``prediction`` (deg), one value per row fitted.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(1, 3, figsize=(13, 4.2), sharey=True)
    units = {"deflection": "Δθ (deg)", "rate": "θ̇ (deg/s)", "acceleration": "θ̈ (deg/s²)"}
    for a, key in zip(ax, units, strict=True):
        x = np.asarray(data[key])
        a.plot(x, data["wing"], ".", color="tab:blue", ms=2, alpha=0.4, label="data")
        a.plot(x, data["prediction"], "-", color="k", lw=1, label="PI prediction")
        r2 = fit["r2_single"][key]
        a.set_title(f"straight line alone R² {r2:.3f}", fontsize=9)
        a.set_xlabel(units[key])
        a.grid(alpha=0.3)
    ax[0].set_ylabel("wing quantity Φ (deg)")
    ax[0].legend(fontsize=8)
    fig.suptitle(f"{title}  PI: K_i {fit['K_i']:.3f}, K_p {fit['K_p_ms']:.2f} ms, "
                 f"R² {fit['r2']:.3f}; {fit['verdict']}", fontsize=8.5)
    fig.tight_layout()
    try:
        return _save(fig, Path(path))
    finally:
        plt.close(fig)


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


def _movie_results(out_root: str | Path):
    """``(name, summary, wingbeats)`` of every analysed movie under ``out_root`` (a movie
    whose files cannot be read is skipped with a warning)."""
    for path in (d / "summary.json" for d in movie_output_dirs(out_root)):
        try:
            s = json.loads(path.read_text())
            wb = pd.read_csv(path.parent / "wingbeats.csv")
        except (OSError, json.JSONDecodeError, pd.errors.ParserError,
                pd.errors.EmptyDataError) as exc:
            log.warning("%s: skipped in the experiment summary (%s)", path.parent, exc)
            continue
        yield path.parent.name, s, wb


def experiment_table(out_root: str | Path) -> pd.DataFrame:
    """One row per movie output under ``out_root`` that has a ``summary.json``.

    Columns: ``movie``, ``max_pitch_deflection_deg``, ``latency_ms``, ``correction_time_ms``,
    each gain with ``_lo`` / ``_hi`` interval ends, ``rms_deg``, ``n_beats``, and the peak
    corrective ``delta_phi_front_deg`` / ``pitch_acceleration_rad_s2`` of the quasi-steady
    wingbeat torque; then the body's acceleration at its pitch extremum (``peak_t_ms``,
    ``peak_acceleration_rad_s2``, ``peak_delta_phi_front_deg``, ``peak_delta_phi_back_deg``;
    Fig. 5a-b), the controller models preferred (``best_model_aic``, ``best_model_bic``,
    ``preferred_reading``, ``reading_delta_aic``) and the stroke-only share of the wing-angle
    attribution (``stroke_share_pct``).
    """
    rows = []
    for name, s, wb in _movie_results(out_root):
        row = {"movie": name}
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
        peak = s.get("peak_acceleration") or {}
        row["peak_t_ms"] = peak.get("t_ms")
        row["peak_acceleration_rad_s2"] = peak.get("pitch_acceleration_rad_s2")
        row["peak_delta_phi_front_deg"] = peak.get("delta_phi_front_deg")
        row["peak_delta_phi_back_deg"] = peak.get("delta_phi_back_deg")
        models = s.get("controller_models") or {}
        row["best_model_aic"] = models.get("best_aic")
        row["best_model_bic"] = models.get("best_bic")
        row["preferred_reading"] = models.get("preferred_reading")
        row["reading_delta_aic"] = models.get("reading_delta_aic")
        attr = s.get("attribution") or {}
        row["stroke_share_pct"] = next(
            (c["share_pct"] for c in attr.get("combinations", ()) if c["corrective"]
             == ["stroke"]), None)
        rows.append(row)
    return pd.DataFrame(rows).astype({"movie": str}) if rows else pd.DataFrame()


_TEXT_COLUMNS = ("movie", "best_model_aic", "best_model_bic", "preferred_reading")


def _with_mean_sd(table: pd.DataFrame) -> pd.DataFrame:
    num = table.drop(columns=[c for c in _TEXT_COLUMNS if c in table]).apply(
        pd.to_numeric, errors="coerce")
    extra = pd.DataFrame([{"movie": "mean", **num.mean().to_dict()},
                          {"movie": "sd", **num.std(ddof=1).to_dict()}])
    return pd.concat([table, extra], ignore_index=True)


#: The fitted controller models, in the order of the population table.
MODEL_NAMES = ("pi", "p", "i", "pd", "pid", "pi_wingbeat")
_MODEL_GAINS = ("K_i", "K_p_ms", "K_d_ms2", "delta_T_ms", "rms_deg")


def model_population(out_root: str | Path) -> pd.DataFrame:
    """The population table of the controller models (the paper's Table I, summarised).

    One row per model of ``summary.json`` ``controller_models`` (``pi``, ``p``, ``i``, ``pd``,
    ``pid`` with a continuous delay, ``pi_wingbeat`` read once per wingbeat): ``movies``
    fitted, mean and sample SD of each gain, of the delay and of the RMS residual, and
    ``wins_aic`` / ``wins_bic``: the movies where that term model has the least criterion
    (for ``pi_wingbeat``: where the wingbeat reading is preferred to the continuous one, ΔAIC
    < −2).
    """
    values = {m: {g: [] for g in _MODEL_GAINS} for m in MODEL_NAMES}
    wins = {m: [0, 0] for m in MODEL_NAMES}
    for _, s, _ in _movie_results(out_root):
        models = s.get("controller_models")
        if not models:
            continue
        for m, fit in models["models"].items():
            if m in values:
                has = {*MODELS[m.removesuffix("_wingbeat")], "delta_T_ms", "rms_deg"}
                for g in _MODEL_GAINS:
                    values[m][g].append(fit[g] if g in has and fit.get(g) is not None
                                        else np.nan)
        for k, key in enumerate(("best_aic", "best_bic")):
            if models.get(key) in wins:
                wins[models[key]][k] += 1
        if models.get("preferred_reading") == "wingbeat":
            wins["pi_wingbeat"][0] += 1
    rows = []
    for m in MODEL_NAMES:
        row = {"model": m, "movies": len(values[m]["K_i"])}
        for g in _MODEL_GAINS:
            v = np.asarray(values[m][g], float)
            row[f"{g}_mean"] = float(np.nanmean(v)) if np.isfinite(v).any() else np.nan
            row[f"{g}_sd"] = float(np.nanstd(v, ddof=1)) if np.isfinite(v).sum() > 1 \
                else np.nan
        row["wins_aic"], row["wins_bic"] = wins[m]
        if m == "pi_wingbeat":
            row["wins_bic"] = np.nan
        rows.append(row)
    return pd.DataFrame(rows)


def _line_fit(x, y) -> dict:
    """Least-squares line of y on x: n, slope, intercept, R² (None where undefined)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    out = {"n": int(ok.sum()), "slope": None, "intercept": None, "r2": None}
    if ok.sum() >= 3 and np.ptp(x[ok]) > 0:
        slope, icpt = np.polyfit(x[ok], y[ok], 1)
        r = np.corrcoef(x[ok], y[ok])[0, 1]
        out.update(slope=float(slope), intercept=float(icpt),
                   r2=float(r * r) if np.isfinite(r) else None)
    return out


def fig5_statistics(table: pd.DataFrame) -> dict:
    """Peak corrective acceleration against Δφ_front (Fig. 5a) and Δφ_back (Fig. 5b).

    Returns ``{"front": line, "back": line, "model_slope_front", "model_slope_back"}``: each
    line the least-squares fit across movies (``n``, ``slope`` in rad/s² per degree,
    ``intercept``, ``r2``), and the quasi-steady model's slopes (rad/s² per degree, body held
    still at 45°, the other stroke angle fixed) near no change.
    """
    if table.empty or "peak_acceleration_rad_s2" not in table:
        nan = {"n": 0, "slope": None, "intercept": None, "r2": None}
        front, back = nan, dict(nan)
    else:
        num = table.apply(pd.to_numeric, errors="coerce")
        y = num["peak_acceleration_rad_s2"]
        front = _line_fit(num["peak_delta_phi_front_deg"], y)
        back = _line_fit(num["peak_delta_phi_back_deg"], y)
    grid = np.array([-1.0, 1.0])
    return {"front": front, "back": back,
            "model_slope_front": float(np.diff(_model_line(grid))[0] / 2),
            "model_slope_back": float(np.diff(_model_line(grid, "back"))[0] / 2)}


def _model_line(dphi: np.ndarray, which: str = "front") -> np.ndarray:
    """Wingbeat-mean pitch acceleration (rad/s²) of the reference fly held still at 45° for
    each change of the front (or back) stroke angle alone (deg)."""
    from dataclasses import replace

    from hullrec.morphology import Morphology

    from .sim.dynamics import WingStroke, cycle_mean_load, mean_pitch_acceleration, trim

    m = Morphology()
    stroke = WingStroke()
    tr = trim(stroke, m)
    stroke = replace(stroke, phi_front_deg=tr.phi_front_deg, phi_back_deg=tr.phi_back_deg)
    dphi = np.atleast_1d(np.asarray(dphi, float))
    if which == "front":
        return mean_pitch_acceleration(stroke, m, tr.phi_front_deg + dphi)
    return np.array([cycle_mean_load(replace(stroke, phi_back_deg=tr.phi_back_deg + d), m,
                                     45.0)[1][1] for d in dphi]) / m.pitch_inertia_kg_m2


def _fig5_panel(a, x, y, which: str, line: dict, beat_points=None) -> None:
    if beat_points is not None:
        a.plot(*beat_points, "o", mfc="none", color="0.5", ms=5,
               label="largest quasi-steady beat")
    a.plot(x, y / 1e3, "o", color="tab:blue", label="at the pitch extremum")
    fin = np.isfinite(np.asarray(x, float))
    span = max(float(np.nanmax(np.abs(x))) if fin.any() else 0.0, 10.0)
    grid = np.linspace(-1.2 * span, 1.2 * span, 25)
    a.plot(grid, _model_line(grid, which) / 1e3, color="0.5", lw=2,
           label=f"quasi-steady model, Δφ_{which} alone")
    r2 = "–" if line["r2"] is None else f"{line['r2']:.2f}"
    a.set_title(f"Fig. 5{'a' if which == 'front' else 'b'}: R² = {r2} (n = {line['n']})",
                fontsize=10)
    a.set_xlabel(f"Δφ_{which} (deg)")
    a.set_ylabel("corrective pitch acceleration (10³ rad/s²)")
    a.legend(fontsize=7)


def _model_table(ax, population: pd.DataFrame | None) -> None:
    ax.set_axis_off()
    if population is None or population.empty or not population["movies"].any():
        ax.text(0.02, 0.5, "no controller model comparison", fontsize=9)
        return

    def ms(row, g, f):
        m, sd = row[f"{g}_mean"], row[f"{g}_sd"]
        if not np.isfinite(m):
            return "–"
        return f"{m:{f}} ± {sd:{f}}" if np.isfinite(sd) else f"{m:{f}}"

    cells = []
    for _, r in population.iterrows():
        cells.append([r["model"].upper().replace("_WINGBEAT", " (wingbeat)"),
                      str(int(r["movies"])), ms(r, "K_i", ".2f"), ms(r, "K_p_ms", ".1f"),
                      ms(r, "K_d_ms2", ".2f"), ms(r, "delta_T_ms", ".1f"),
                      ms(r, "rms_deg", ".2f"), str(int(r["wins_aic"])),
                      "–" if not np.isfinite(r["wins_bic"]) else str(int(r["wins_bic"]))])
    table = ax.table(cellText=cells, colLabels=["model", "movies", "K_i", "K_p (ms)",
                                                "K_d (ms²)", "ΔT (ms)", "RMS (deg)",
                                                "wins AIC", "wins BIC"],
                     loc="center", cellLoc="center")
    table.auto_set_font_size(False)
    table.set_fontsize(8)
    table.scale(1.0, 1.4)
    ax.set_title("controller models: mean ± SD over movies, and how often each wins "
                 "(wingbeat row: movies preferring the once-per-wingbeat reading)",
                 fontsize=9)


def plot_experiment(table: pd.DataFrame, population: pd.DataFrame | None = None):
    """The batch figure: Fig. 5a-d of :func:`experiment_table`'s rows, and the controller
    models' population table (:func:`model_population`)."""
    plt = _pyplot()
    fig = plt.figure(figsize=(15, 9))
    grid = fig.add_gridspec(2, 3)
    ax = [fig.add_subplot(grid[0, k]) for k in range(3)] + [fig.add_subplot(grid[1, 0])]
    num = table.apply(pd.to_numeric, errors="coerce")
    stats = fig5_statistics(table)
    y = num["peak_acceleration_rad_s2"] if "peak_acceleration_rad_s2" in num else \
        pd.Series(np.nan, index=num.index)
    xf = num.get("peak_delta_phi_front_deg", pd.Series(np.nan, index=num.index))
    xb = num.get("peak_delta_phi_back_deg", pd.Series(np.nan, index=num.index))
    _fig5_panel(ax[0], xf, y, "front", stats["front"],
                (num["delta_phi_front_deg"], num["pitch_acceleration_rad_s2"] / 1e3))
    _fig5_panel(ax[1], xb, y, "back", stats["back"])
    # (c) latency histogram, ΔT mean ± SD band
    a = ax[2]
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
    a.set_title("Fig. 5c", fontsize=10)
    # (d) correction time against deflection
    a = ax[3]
    dx, ct = num["max_pitch_deflection_deg"].abs(), num["correction_time_ms"]
    ok = np.isfinite(dx) & np.isfinite(ct)
    a.plot(dx[ok], ct[ok], "o", color="tab:blue")
    title = "Fig. 5d"
    if ok.sum() >= 3:
        r2 = np.corrcoef(dx[ok], ct[ok])[0, 1] ** 2
        m, sd = ct[ok].mean(), ct[ok].std(ddof=1)
        a.axhline(m, color="k", lw=1)
        a.axhline(m - sd, color="k", lw=1, ls="--")
        a.axhline(m + sd, color="k", lw=1, ls="--")
        title += f": R² = {r2:.2f}"
    a.set_title(title, fontsize=10)
    a.set_xlabel("|max pitch deflection| (deg)")
    a.set_ylabel("correction time (ms)")
    for a in ax:
        a.grid(alpha=0.3)
    _model_table(fig.add_subplot(grid[1, 1:]), population)
    fig.tight_layout()
    return fig


def write_experiment_report(out_root: str | Path) -> tuple[Path, Path] | None:
    """``OUT/experiment_summary.csv``, ``.png`` and ``.json`` over every analysed movie under
    ``out_root`` (None when there is none). The JSON holds the Fig. 5a-b statistics
    (:func:`fig5_statistics`) and the controller models' population table
    (:func:`model_population`, as ``models``: one object per model)."""
    from calibration.io import atomic_write_text

    out_root = Path(out_root)
    table = experiment_table(out_root)
    if table.empty:
        return None
    csv = out_root / "experiment_summary.csv"
    atomic_write_text(csv, _with_mean_sd(table).to_csv(index=False, float_format="%.6g"))
    population = model_population(out_root)
    stats = {"movies": len(table), "fig5": fig5_statistics(table),
             "models": [{k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                         for k, v in row.items()} for row in population.to_dict("records")],
             "readings": {r: int((table["preferred_reading"] == r).sum())
                          for r in ("continuous", "wingbeat", "either")}}
    atomic_write_text(out_root / "experiment_summary.json",
                      json.dumps(stats, indent=2, default=_json_number) + "\n")
    fig = plot_experiment(table, population)
    try:
        png = _save(fig, out_root / "experiment_summary.png")
    finally:
        _pyplot().close(fig)
    return csv, png


def _json_number(x):
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return float(x) if np.isfinite(x) else None
    raise TypeError(f"not JSON: {type(x).__name__}")
