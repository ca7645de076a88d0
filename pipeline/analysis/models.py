"""Controller model comparison on one movie: which terms, and which reading of the delay.

Term models (the paper's nomenclature: the controller's input is the pitch rate, so its
integral is the pitch deflection and its derivative the pitch acceleration)::

    P    Δφ_front = K_p θ̇
    I    Δφ_front = K_i Δθ
    PI   Δφ_front = K_p θ̇ + K_i Δθ
    PD   Δφ_front = K_p θ̇ + K_d θ̈
    PID  Δφ_front = K_p θ̇ + K_i Δθ + K_d θ̈

each with its inputs taken at ``t − ΔT`` (the *continuous-delay* reading, ΔT on a grid from 0
to 20 ms); Δθ, θ̇ and θ̈ are one-wingbeat means (θ̈ the rate of change of the one-wingbeat
mean rate over a further wingbeat, so that the in-stroke oscillation is removed from all
three). The PI controller is also fitted in the *once-per-wingbeat* reading of the paper's
simulation: the front stroke angle of beat *k* is set at the back flip before it from the
means of Δθ and θ̇ over a whole wingbeat, back flip to back flip, ``j`` beats earlier
(``j`` = 1, 2, 3; delays quantised to whole wingbeats).

Every model is fitted to the same wingbeats: those whose inputs exist at every delay and lag
(before the first defined value the fly is taken to be in its pre-onset steady flight, with
zero deflection, rate and acceleration, as the simulator assumes). The gains are exact least
squares at each delay or lag; the best minimises the residual sum of squares. Models are
ranked by information criteria with σ known, the larger of the PID fit's residual SD and the
measurement uncertainty of Δφ_front (1° per beat by default, as the controller intervals)::

    AIC = SSR / σ² + 2 k,    BIC = SSR / σ² + k ln n

``k`` the number of gains plus one (the delay or lag), ``n`` the wingbeats. A model whose AIC is
within 2 of the best is not distinguishable from it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["MODELS", "ModelComparison", "ModelFit", "back_flip_times", "compare_controllers"]

#: The term models and the gains each fits (units: K_i deg/deg, K_p ms, K_d ms²).
MODELS = {
    "pi": ("K_i", "K_p_ms"),
    "p": ("K_p_ms",),
    "i": ("K_i",),
    "pd": ("K_p_ms", "K_d_ms2"),
    "pid": ("K_i", "K_p_ms", "K_d_ms2"),
}
_COLUMN = {"K_i": 0, "K_p_ms": 1, "K_d_ms2": 2}


@dataclass(frozen=True)
class ModelFit:
    """One fitted model.

    Attributes
    ----------
    model : str
        A key of :data:`MODELS`.
    reading : {"continuous", "wingbeat"}
    gains : dict
        ``K_i`` (deg/deg), ``K_p_ms`` (ms), ``K_d_ms2`` (ms²); 0 for a term the model lacks.
    delta_T_ms : float
        The delay (continuous), or the mean time from the input window's centre to the
        front flip (wingbeat).
    lag_beats : int or None
        Wingbeats back (wingbeat reading only).
    rms_deg : float
    aic, bic : float
    n_params : int
    """

    model: str
    reading: str
    gains: dict = field(hash=False)
    delta_T_ms: float
    lag_beats: int | None
    ssr: float
    rms_deg: float
    n_params: int
    aic: float = float("nan")
    bic: float = float("nan")

    @property
    def name(self) -> str:
        return self.model if self.reading == "continuous" else f"{self.model}_wingbeat"

    def to_dict(self) -> dict:
        return {"model": self.model, "reading": self.reading, **self.gains,
                "delta_T_ms": self.delta_T_ms, "lag_beats": self.lag_beats,
                "rms_deg": self.rms_deg, "n_params": self.n_params, "aic": self.aic,
                "bic": self.bic}


@dataclass(frozen=True)
class ModelComparison:
    """All fits of one movie and the verdicts.

    Attributes
    ----------
    fits : tuple of ModelFit
        The five term models (continuous) and ``pi`` in the wingbeat reading.
    n_beats : int
    sigma_deg : float
        σ of the criteria.
    best_aic, best_bic : str
        The term model with the least criterion.
    reading_delta_aic : float
        AIC of the wingbeat reading minus the continuous one (PI): > 2 favours continuous,
        < −2 the wingbeat reading.
    preferred_reading : str
        ``continuous``, ``wingbeat`` or ``either`` (within 2).
    """

    fits: tuple[ModelFit, ...]
    n_beats: int
    sigma_deg: float
    best_aic: str
    best_bic: str
    reading_delta_aic: float
    preferred_reading: str

    def fit(self, name: str) -> ModelFit:
        """The fit named ``pi``, ``pd``, ..., or ``pi_wingbeat``."""
        return next(f for f in self.fits if f.name == name)

    def to_dict(self) -> dict:
        return {"n_beats": self.n_beats, "sigma_deg": self.sigma_deg,
                "best_aic": self.best_aic, "best_bic": self.best_bic,
                "reading_delta_aic": self.reading_delta_aic,
                "preferred_reading": self.preferred_reading,
                "models": {f.name: f.to_dict() for f in self.fits}}


def back_flip_times(t_ms: np.ndarray, stroke_deg: np.ndarray, start: np.ndarray,
                    stop: np.ndarray) -> np.ndarray:
    """Time (ms) of each beat's back flip: the maximum of the stroke between its front flips
    (NaN for a beat without a stroke angle)."""
    s = np.asarray(stroke_deg, float)
    out = np.full(len(start), np.nan)
    for k, (a, b) in enumerate(zip(start, stop, strict=True)):
        seg = s[a:b]
        if np.isfinite(seg).any():
            out[k] = float(np.asarray(t_ms, float)[a + int(np.nanargmax(seg))])
    return out


def _padded(t, x):
    """Interpolator of ``x(t)``: 0 before its first finite sample when that time is before the
    onset (steady flight), NaN elsewhere outside its samples."""
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    fin = np.isfinite(x)
    tf, xf = t[fin], x[fin]

    def at(q):
        q = np.asarray(q, float)
        if not len(tf):
            return np.where(q < 0, 0.0, np.nan)
        out = np.interp(q, tf, xf)
        out = np.where(q < tf[0], np.where(q < 0, 0.0, np.nan), out)
        return np.where(q > tf[-1], np.nan, out)

    return at


def _cumulative(t, x):
    """``C(q) = ∫ x dt`` from the first finite sample (trapezoid), 0 before it when that is
    before the onset; NaN elsewhere outside the samples."""
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    fin = np.isfinite(x)
    tf, xf = t[fin], x[fin]
    c = np.concatenate([[0.0], np.cumsum(0.5 * (xf[1:] + xf[:-1]) * np.diff(tf))])
    return _padded(tf, c)


def _lstsq(x, y):
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    return coef, float(np.sum((y - x @ coef) ** 2))


def compare_controllers(beat_t_ms: np.ndarray, delta_phi_front_deg: np.ndarray,
                        t_ms: np.ndarray, delta_pitch_deg: np.ndarray,
                        pitch_rate_deg_s: np.ndarray, pitch_accel_deg_s2: np.ndarray, *,
                        raw_delta_pitch_deg: np.ndarray | None = None,
                        back_flip_ms: np.ndarray | None = None,
                        delays_ms: np.ndarray | None = None, lags=(1, 2, 3),
                        phi_front_sd_deg: float = 1.0) -> ModelComparison:
    """Fit and rank the controller models (see the module notes).

    Parameters
    ----------
    beat_t_ms, delta_phi_front_deg : numpy.ndarray, shape (k,)
        One point per wingbeat (front-flip time, Δφ_front).
    t_ms : numpy.ndarray, shape (n,)
        Frame times (ms from the onset).
    delta_pitch_deg, pitch_rate_deg_s, pitch_accel_deg_s2 : numpy.ndarray, shape (n,)
        The continuous reading's inputs: one-wingbeat means of the deflection (deg), rate
        (deg/s) and acceleration (deg/s²), centred on each time.
    raw_delta_pitch_deg : numpy.ndarray, shape (n,), optional
        Per-frame pitch deflection (deg), for the wingbeat reading's window means.
    back_flip_ms : numpy.ndarray, shape (k,), optional
        Each beat's back-flip time; without it (or ``raw_delta_pitch_deg``) the wingbeat
        reading is left out.
    delays_ms : numpy.ndarray, optional
        ΔT grid; default 0 to 20 ms every 0.05 ms.
    lags : sequence of int
        Wingbeat lags of the wingbeat reading.
    phi_front_sd_deg : float
        Floor of σ (deg).

    Raises
    ------
    ValueError
        Fewer wingbeats than the PID model's parameters + 2.
    """
    delays = np.arange(0.0, 20.0 + 1e-9, 0.05) if delays_ms is None else \
        np.asarray(delays_ms, float)
    tb = np.asarray(beat_t_ms, float)
    y = np.asarray(delta_phi_front_deg, float)
    inputs = [_padded(t_ms, delta_pitch_deg),
              _padded(t_ms, np.asarray(pitch_rate_deg_s, float) / 1e3),
              _padded(t_ms, np.asarray(pitch_accel_deg_s2, float) / 1e6)]
    design = np.stack([np.column_stack([f(tb - d) for f in inputs]) for d in delays])
    ok = np.isfinite(y) & np.isfinite(tb) & np.isfinite(design).all(axis=(0, 2))

    wingbeat = raw_delta_pitch_deg is not None and back_flip_ms is not None and len(lags)
    if wingbeat:
        bf = np.asarray(back_flip_ms, float)
        period = float(np.nanmedian(np.diff(bf)))
        idx = np.arange(len(tb))
        # back flips before the first beat's, extrapolated by whole periods
        pad = max(lags) + 2
        ext = np.concatenate([bf[0] - period * np.arange(pad, 0, -1), bf])
        cum = _cumulative(t_ms, raw_delta_pitch_deg)
        level = _padded(t_ms, raw_delta_pitch_deg)
        windows = {}
        for j in lags:
            # beat k's preceding back flip is beat k-1's; its input window ends j-1 beats
            # before that one: [bf[k-j-1], bf[k-j]]
            hi = ext[idx - j + pad]
            lo = ext[idx - j - 1 + pad]
            width = hi - lo
            with np.errstate(invalid="ignore", divide="ignore"):
                mean = (cum(hi) - cum(lo)) / width
                rate = (level(hi) - level(lo)) / (width * 1e-3) / 1e3
            windows[j] = (np.column_stack([mean, rate]), 0.5 * (lo + hi))
            ok &= np.isfinite(windows[j][0]).all(axis=1)
    y, design = y[ok], design[:, ok]
    n = len(y)
    if n < len(MODELS["pid"]) + 3:
        raise ValueError(f"{n} wingbeats are too few to compare the controller models")

    fits = []
    for model, gains in MODELS.items():
        cols = [_COLUMN[g] for g in gains]
        best = None
        for d, x in zip(delays, design, strict=True):
            coef, ssr = _lstsq(x[:, cols], y)
            if best is None or ssr < best[0] - 1e-12:
                best = (ssr, coef, d)
        ssr, coef, d = best
        g = {"K_i": 0.0, "K_p_ms": 0.0, "K_d_ms2": 0.0} | dict(
            zip(gains, map(float, coef), strict=True))
        fits.append(ModelFit(model, "continuous", g, round(float(d), 6), None, ssr,
                             float(np.sqrt(ssr / n)), len(gains) + 1))
    if wingbeat:
        best = None
        for j in lags:
            x, centre = windows[j][0][ok], windows[j][1][ok]
            coef, ssr = _lstsq(x, y)
            if best is None or ssr < best[0] - 1e-12:
                best = (ssr, coef, j, float(np.mean(tb[ok] - centre)))
        ssr, coef, j, lag_ms = best
        fits.append(ModelFit("pi", "wingbeat", {"K_i": float(coef[0]),
                                                "K_p_ms": float(coef[1]), "K_d_ms2": 0.0},
                             lag_ms, int(j), ssr, float(np.sqrt(ssr / n)), 3))
    full = next(f for f in fits if f.model == "pid")
    sigma2 = max(full.ssr / max(n - full.n_params, 1), phi_front_sd_deg**2, 1e-12)
    fits = tuple(ModelFit(f.model, f.reading, f.gains, f.delta_T_ms, f.lag_beats, f.ssr,
                          f.rms_deg, f.n_params, f.ssr / sigma2 + 2 * f.n_params,
                          f.ssr / sigma2 + f.n_params * np.log(n)) for f in fits)
    terms = [f for f in fits if f.reading == "continuous"]
    best_aic = min(terms, key=lambda f: f.aic).model
    best_bic = min(terms, key=lambda f: f.bic).model
    if wingbeat:
        pi = next(f for f in terms if f.model == "pi")
        delta = float(fits[-1].aic - pi.aic)
        preferred = "continuous" if delta > 2 else "wingbeat" if delta < -2 else "either"
    else:
        delta, preferred = float("nan"), "continuous"
    return ModelComparison(fits, n, float(np.sqrt(sigma2)), best_aic, best_bic, delta,
                           preferred)
