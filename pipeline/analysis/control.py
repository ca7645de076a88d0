"""The paper's controller fit: Δφ_front = K_p θ̇(t − ΔT) + K_i Δθ(t − ΔT), one point per beat.

For a fixed delay the model is linear in the gains, so the global least-squares minimum over
a dense ΔT grid is exact: ordinary least squares at every ΔT, then the best ΔT. Confidence
intervals are χ²-based, with σ the larger of the best fit's residual SD and the stated
measurement uncertainty of Δφ_front (``phi_front_sd_deg``; a fit to a handful of wingbeats
can leave residuals far below the real uncertainty, and intervals from them alone are too
narrow to hold the truth): for each ΔT the gains' χ² is a
quadratic, and a parameter's interval is the range of values it takes inside the
χ²_min + Δχ² region over all ΔT, Δχ² the ``level`` quantile of χ² with one degree of freedom
(3.84 for the default 95 %; 1 gives the 68 % "1σ" intervals).

The inputs are the body's pitch deflection and rate as the controller sees them: the caller
passes one-wingbeat means (:func:`pipeline.analysis.summary.window_mean`), so that the fit
is not driven by the in-stroke oscillation of the body.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats

__all__ = ["ControllerFit", "controller_response", "fit_controller"]


@dataclass(frozen=True)
class ControllerFit:
    """A fitted controller (gains: K_i dimensionless, deg per deg; K_p in ms).

    ``*_ci`` are ``(low, high)`` at confidence ``ci_level``; ``rms_deg`` the RMS residual of
    Δφ_front; ``kind`` one of ``pi``, ``p``, ``i``.
    """

    kind: str
    K_i: float
    K_p_ms: float
    delta_T_ms: float
    K_i_ci: tuple[float, float]
    K_p_ms_ci: tuple[float, float]
    delta_T_ms_ci: tuple[float, float]
    rms_deg: float
    n_beats: int
    ci_level: float = 0.95

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def fit_controller(beat_t_ms: np.ndarray, delta_phi_front_deg: np.ndarray, t_ms: np.ndarray,
                   delta_pitch_deg: np.ndarray, pitch_rate_deg_s: np.ndarray, *,
                   kind: str = "pi", delays_ms: np.ndarray | None = None,
                   level: float = 0.95, phi_front_sd_deg: float = 1.0) -> ControllerFit:
    """Fit the controller to the wingbeats (see the module notes).

    Parameters
    ----------
    beat_t_ms, delta_phi_front_deg : numpy.ndarray, shape (k,)
        One point per wingbeat.
    t_ms, delta_pitch_deg, pitch_rate_deg_s : numpy.ndarray, shape (n,)
        The body's pitch change from its reference and pitch rate, per frame.
    kind : {"pi", "p", "i"}
    delays_ms : numpy.ndarray, optional
        ΔT grid; default 0 to 20 ms every 0.05 ms.
    level : float
        Confidence level of the intervals.
    phi_front_sd_deg : float
        Measurement uncertainty (SD, deg) of each wingbeat's Δφ_front, a floor for σ. The
        default, 1°, is the per-beat φ_front error of our reconstruction on simulated movies
        (0.6-1.0° RMS); 0 uses the residuals alone.

    Raises
    ------
    ValueError
        Fewer beats than parameters + 2.
    """
    delays = np.arange(0.0, 20.0 + 1e-9, 0.05) if delays_ms is None else \
        np.asarray(delays_ms, float)
    y = np.asarray(delta_phi_front_deg, float)
    tb = np.asarray(beat_t_ms, float)
    ok = np.isfinite(y) & np.isfinite(tb)
    y, tb = y[ok], tb[ok]
    cols = {"pi": (0, 1), "p": (1,), "i": (0,)}[kind]
    n_par = len(cols) + 1
    if len(y) < n_par + 2:
        raise ValueError(f"{len(y)} wingbeats are too few to fit a {kind.upper()} controller")
    t = np.asarray(t_ms, float)
    fin = np.isfinite(delta_pitch_deg) & np.isfinite(pitch_rate_deg_s)
    res = []
    for d in delays:
        tt = tb - d
        x = np.column_stack([np.interp(tt, t[fin], np.asarray(delta_pitch_deg)[fin]),
                             np.interp(tt, t[fin], np.asarray(pitch_rate_deg_s)[fin]) / 1e3])
        inside = (tt >= t[fin][0]) & (tt <= t[fin][-1])
        x = x[:, cols]
        x[~inside] = np.nan
        good = np.isfinite(x).all(1)
        a, yy = x[good], y[good]
        if len(yy) < n_par + 2:
            res.append((np.inf, None, None, 0))
            continue
        coef, *_ = np.linalg.lstsq(a, yy, rcond=None)
        ssr = float(np.sum((yy - a @ coef) ** 2))
        res.append((ssr, coef, np.linalg.pinv(a.T @ a), len(yy)))
    ssr = np.array([r[0] for r in res])
    best = int(np.argmin(ssr))
    ssr_min, coef, _, n = res[best]
    if coef is None:
        raise ValueError("no delay leaves enough wingbeats to fit the controller")
    sigma2 = max(ssr_min / max(n - n_par, 1), phi_front_sd_deg**2, 1e-12)
    chi_min = ssr_min / sigma2
    dchi2 = float(stats.chi2.ppf(level, 1))
    lo = np.full(len(cols), np.inf)
    hi = np.full(len(cols), -np.inf)
    d_in = []
    for d, (s, c, cov, _) in zip(delays, res, strict=True):
        if c is None:
            continue
        room = chi_min + dchi2 - s / sigma2
        if room < 0:
            continue
        d_in.append(d)
        half = np.sqrt(room * sigma2 * np.diag(cov))
        lo = np.minimum(lo, c - half)
        hi = np.maximum(hi, c + half)
    gains = dict(zip(cols, coef, strict=True))
    ci = {c: (float(lo[k]), float(hi[k])) for k, c in enumerate(cols)}
    # the delay's interval ends where the χ² profile crosses the threshold, between grid points
    prof = ssr / sigma2 - (chi_min + dchi2)  # <= 0 inside

    def edge(i, j):  # crossing between inside grid point i and its neighbour j
        if j < 0 or j >= len(delays) or not np.isfinite(prof[j]):
            return float(delays[i])
        return float(delays[i] + (delays[j] - delays[i]) * prof[i] / (prof[i] - prof[j]))

    i_lo = delays.tolist().index(min(d_in))
    i_hi = delays.tolist().index(max(d_in))
    dt_ci = (edge(i_lo, i_lo - 1), edge(i_hi, i_hi + 1))
    nan2 = (float("nan"), float("nan"))
    return ControllerFit(
        kind=kind,
        K_i=float(gains.get(0, 0.0)),
        K_p_ms=float(gains.get(1, 0.0)),
        delta_T_ms=float(delays[best]),
        K_i_ci=ci.get(0, nan2),
        K_p_ms_ci=ci.get(1, nan2),
        delta_T_ms_ci=dt_ci,
        rms_deg=float(np.sqrt(ssr_min / n)),
        n_beats=int(n),
        ci_level=float(level),
    )


def controller_response(fit: dict, t_ms: np.ndarray, delta_pitch_deg: np.ndarray,
                        pitch_rate_deg_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Δφ_front of a fitted controller over time, and its P and I parts (deg).

    Parameters
    ----------
    fit : dict
        A ``controller`` entry of ``summary.json`` (``K_i``, ``K_p_ms``, ``delta_T_ms``).
    t_ms, delta_pitch_deg, pitch_rate_deg_s : numpy.ndarray, shape (n,)
        The controller's inputs (one-wingbeat means), as given to :func:`fit_controller`.

    Returns
    -------
    total, p_part, i_part : numpy.ndarray, shape (n,)
        At each ``t_ms``, from the inputs at ``t_ms − ΔT`` (NaN before the data start).
    """
    t = np.asarray(t_ms, float)
    fin = np.isfinite(delta_pitch_deg) & np.isfinite(pitch_rate_deg_s)
    tt = t - fit["delta_T_ms"]
    inside = (tt >= t[fin][0]) & (tt <= t[fin][-1]) if fin.any() else np.zeros(len(t), bool)
    d = np.interp(tt, t[fin], np.asarray(delta_pitch_deg)[fin]) if fin.any() else tt * np.nan
    r = np.interp(tt, t[fin], np.asarray(pitch_rate_deg_s)[fin]) if fin.any() else tt * np.nan
    i_part = np.where(inside, fit["K_i"] * d, np.nan)
    p_part = np.where(inside, fit["K_p_ms"] * r / 1e3, np.nan)
    return p_part + i_part, p_part, i_part
