"""Tethered flies under an imposed pitch oscillation: the PI controller without delay, and
whether the pitch acceleration adds anything (the paper's supplement, after Dickinson 1999).

The model, for a wing quantity Φ (stroke amplitude or φ_front) against the body pitch θ::

    Φ(t) = K_p θ̇(t − ΔT) + K_i Δθ(t − ΔT) + Φ_mean                  (PI)
    Φ(t) = K_p θ̇(t − ΔT) + K_i Δθ(t − ΔT) + K_d θ̈(t − ΔT) + Φ_mean   (PID)

with Δθ the pitch minus its mean over the table and ΔT fixed (the paper takes ΔT = 0: its
period, 630 ms, is long beside the latency). Both are ordinary least squares. θ̇ and θ̈ come
from the pitch itself: a cubic Savitzky–Golay filter over ``window_ms`` when the times are evenly
spaced, second-order differences otherwise.

What the fit can and cannot tell:

- **The acceleration term** is tested by the F-test of the PID against the PI fit (one added
  parameter) and by ΔAIC = AIC_PID − AIC_PI (Gaussian likelihood, σ unknown): ΔAIC > 0 and
  p > 0.05 mean acceleration adds nothing. Under a *single* sine, though, θ̈ = −ω² Δθ: the
  acceleration is the deflection over again and no fit can separate K_d from K_i. The fit then
  says so (``pid_identifiable`` false, when θ̈ regressed on Δθ, θ̇ and a constant has
  R² > 0.999) instead of reporting a test that cannot fail. A forcing with a second frequency
  makes the term testable.
- **The delay** cannot be fitted from a single sine either (the response has two numbers, an
  amplitude and a phase, for three unknowns). A true delay ΔT fitted as 0 reads as
  ``K_p − K_i ΔT`` for the proportional gain (and ``K_i + K_p ΔT ω²``, nearly ``K_i``), and under
  a two-frequency forcing as a spurious acceleration term ``K_d ≈ −K_p ΔT + K_i ΔT²/2``; give
  the delay when it is known.

R² values: of the PI prediction against Φ, and, for comparison, of the best straight line of Φ
against each of Δθ, θ̇ and θ̈ alone (the paper's Φ against θ̇ alone: 0.556).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats
from scipy.signal import savgol_filter

__all__ = ["COLLINEAR_R2", "SinusoidFit", "fit_sinusoid", "pitch_derivatives"]

#: Above this R² of θ̈ on (Δθ, θ̇, 1) the acceleration term is not identifiable.
COLLINEAR_R2 = 0.999


@dataclass(frozen=True)
class SinusoidFit:
    """Result of :func:`fit_sinusoid` (gains: K_i deg/deg, K_p ms, K_d ms²).

    Attributes
    ----------
    n : int
        Rows fitted.
    delay_ms : float
        ΔT used.
    pitch_mean_deg : float
        The mean pitch Δθ is taken from.
    K_i, K_p_ms, phi_mean_deg, rms_deg, r2 :
        The PI fit, its RMS residual and R².
    r2_single : dict
        R² of Φ against a straight line in ``deflection``, ``rate`` or ``acceleration`` alone.
    accel_collinearity_r2 : float
        R² of θ̈ regressed on Δθ, θ̇ and a constant.
    pid_identifiable : bool
    K_i_pid, K_p_ms_pid, K_d_ms2, f_stat, p_value, delta_aic : float or None
        The PID fit and its test against the PI fit (None when not identifiable).
    verdict : str
        One line.
    """

    n: int
    delay_ms: float
    pitch_mean_deg: float
    K_i: float
    K_p_ms: float
    phi_mean_deg: float
    rms_deg: float
    r2: float
    r2_single: dict
    accel_collinearity_r2: float
    pid_identifiable: bool
    K_i_pid: float | None
    K_p_ms_pid: float | None
    K_d_ms2: float | None
    f_stat: float | None
    p_value: float | None
    delta_aic: float | None
    verdict: str

    def to_dict(self) -> dict:
        return asdict(self)


def pitch_derivatives(t_ms: np.ndarray, pitch_deg: np.ndarray,
                      window_ms: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
    """Pitch rate (deg/s) and acceleration (deg/s²) of a pitch series.

    Parameters
    ----------
    t_ms, pitch_deg : numpy.ndarray, shape (n,)
        Increasing times (ms) and finite pitch (deg).
    window_ms : float
        Savitzky–Golay window (cubic) when the times are evenly spaced: the smallest odd
        number of samples spanning it, at least 5; 0 for plain differences.
    """
    t = np.asarray(t_ms, float) * 1e-3
    x = np.asarray(pitch_deg, float)
    dt = np.diff(t)
    even = len(t) >= 5 and np.allclose(dt, dt.mean(), rtol=1e-6, atol=0)
    if even and window_ms > 0:
        k = max(5, int(np.ceil(window_ms * 1e-3 / dt.mean())) // 2 * 2 + 1)
        k = min(k, len(x) if len(x) % 2 else len(x) - 1)
        if k >= 5:
            return (savgol_filter(x, k, 3, deriv=1, delta=dt.mean(), mode="interp"),
                    savgol_filter(x, k, 3, deriv=2, delta=dt.mean(), mode="interp"))
    order = 2 if len(t) >= 3 else 1
    rate = np.gradient(x, t, edge_order=order)
    return rate, np.gradient(rate, t, edge_order=order)


def _r2(y, pred):
    ss = float(np.sum((y - y.mean()) ** 2))
    return 1.0 - float(np.sum((y - pred) ** 2)) / ss if ss > 0 else float("nan")


def _ols(x, y):
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    pred = x @ coef
    return coef, pred, float(np.sum((y - pred) ** 2))


def fit_sinusoid(t_ms: np.ndarray, pitch_deg: np.ndarray, wing_deg: np.ndarray, *,
                 delay_ms: float = 0.0, window_ms: float = 20.0,
                 alpha: float = 0.05) -> SinusoidFit:
    """Fit the PI and PID models of the module notes to one tethered recording.

    Parameters
    ----------
    t_ms : numpy.ndarray, shape (n,)
        Time (ms), increasing.
    pitch_deg : numpy.ndarray, shape (n,)
        Body pitch (deg), finite.
    wing_deg : numpy.ndarray, shape (n,)
        The wing quantity Φ (deg); NaN rows are left out of the fit.
    delay_ms : float
        ΔT (≥ 0); rows whose ``t − ΔT`` lies before the first time are left out.
    window_ms : float
        Differentiation window (:func:`pitch_derivatives`).
    alpha : float
        Significance level of the verdict.

    Raises
    ------
    ValueError
        Fewer than 8 usable rows, times not increasing, or a pitch that does not vary.
    """
    t = np.asarray(t_ms, float)
    p = np.asarray(pitch_deg, float)
    w = np.asarray(wing_deg, float)
    if len(t) < 8:
        raise ValueError(f"{len(t)} rows are too few (need 8 or more)")
    if not np.all(np.diff(t) > 0):
        raise ValueError("the times must increase from row to row")
    if not np.isfinite(p).all() or not np.isfinite(t).all():
        raise ValueError("the time and pitch must be numbers in every row")
    if delay_ms < 0 or not np.isfinite(delay_ms):
        raise ValueError("the delay must be a number >= 0")
    rate, accel = pitch_derivatives(t, p, window_ms)
    mean = float(p.mean())
    q = t - delay_ms
    use = np.isfinite(w) & (q >= t[0])
    if use.sum() < 8:
        raise ValueError(f"{int(use.sum())} rows with a wing value (after the delay) are "
                         "too few (need 8 or more)")
    d = np.interp(q[use], t, p) - mean
    r = np.interp(q[use], t, rate) / 1e3      # deg/ms: K_p in ms
    a = np.interp(q[use], t, accel) / 1e6     # deg/ms²: K_d in ms²
    y = w[use]
    n = len(y)
    if np.ptp(d) == 0:
        raise ValueError("the pitch does not vary")
    one = np.ones(n)
    coef, pred, ssr_pi = _ols(np.column_stack([d, r, one]), y)
    single = {}
    for key, x in (("deflection", d), ("rate", r), ("acceleration", a)):
        single[key] = _r2(y, _ols(np.column_stack([x, one]), y)[1])
    _, a_fit, _ = _ols(np.column_stack([d, r, one]), a)
    collinear = _r2(a, a_fit)
    identifiable = bool(np.isfinite(collinear) and collinear <= COLLINEAR_R2) and n > 5
    pid = dict(K_i_pid=None, K_p_ms_pid=None, K_d_ms2=None, f_stat=None, p_value=None,
               delta_aic=None)
    if identifiable:
        c4, _, ssr_pid = _ols(np.column_stack([d, r, a, one]), y)
        dof = n - 4
        f = (ssr_pi - ssr_pid) / (ssr_pid / dof) if ssr_pid > 0 else float("inf")
        pval = float(stats.f.sf(f, 1, dof))
        daic = float(n * np.log(ssr_pid / ssr_pi) + 2) if ssr_pi > 0 and ssr_pid > 0 \
            else float("nan")
        pid = dict(K_i_pid=float(c4[0]), K_p_ms_pid=float(c4[1]), K_d_ms2=float(c4[2]),
                   f_stat=float(f), p_value=pval, delta_aic=daic)
        if pval < alpha:
            verdict = (f"the acceleration term is significant (F = {f:.2f}, p = {pval:.2g}, "
                       f"ΔAIC = {daic:+.1f}; K_d {c4[2]:.3g} ms²)")
        else:
            verdict = (f"acceleration adds nothing (F = {f:.2f}, p = {pval:.2g}, "
                       f"ΔAIC = {daic:+.1f})")
    else:
        verdict = (f"the acceleration term cannot be tested: θ̈ is almost a multiple of Δθ "
                   f"(R² {collinear:.4f}; a single-frequency forcing, θ̈ = −ω² Δθ)")
    return SinusoidFit(
        n=n, delay_ms=float(delay_ms), pitch_mean_deg=mean, K_i=float(coef[0]),
        K_p_ms=float(coef[1]), phi_mean_deg=float(coef[2]),
        rms_deg=float(np.sqrt(ssr_pi / n)), r2=_r2(y, pred), r2_single=single,
        accel_collinearity_r2=float(collinear), pid_identifiable=identifiable,
        verdict=verdict, **pid)
