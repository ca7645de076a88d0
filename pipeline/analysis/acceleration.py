"""Peak corrective pitch acceleration of a movie, measured from the body pitch (Fig. 5a-b).

As in the paper, the acceleration is read at the extremum of the body pitch from a quadratic
fit. The pitch is first averaged over one wingbeat (a running mean of width ``period``): this
removes the in-stroke oscillation exactly and leaves the curvature of a quadratic unchanged. A
quadratic ``a t² + b t + c`` is then fitted by least squares over one wingbeat on either side of
the extremum of that mean; ``2a`` is the acceleration and ``−b / 2a`` the time of the extremum.
The front and back stroke angles of the wingbeat holding the extremum are read beside it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["PeakAcceleration", "peak_pitch_acceleration"]


@dataclass(frozen=True)
class PeakAcceleration:
    """The body's pitch acceleration at its extremum after the onset.

    Attributes
    ----------
    t_ms : float
        Time of the extremum (ms from the onset), from the quadratic.
    pitch_acceleration_rad_s2 : float
        ``θ̈`` there (rad/s², + nose up); corrective when opposite in sign to the deflection.
    beat : int
        Index of the wingbeat holding ``t_ms``.
    delta_phi_front_deg, delta_phi_back_deg : float
        That beat's front and back stroke angles minus their pre-onset baselines (deg).
    fit_window_ms : float
        Half-width of the fitted window (one wingbeat).
    """

    t_ms: float
    pitch_acceleration_rad_s2: float
    beat: int
    delta_phi_front_deg: float
    delta_phi_back_deg: float
    fit_window_ms: float

    def to_dict(self) -> dict:
        return asdict(self)


def peak_pitch_acceleration(t_ms: np.ndarray, mean_pitch_deg: np.ndarray, deflection_deg: float,
                            beat_t_ms: np.ndarray, delta_phi_front_deg: np.ndarray,
                            delta_phi_back_deg: np.ndarray, period_ms: float, *,
                            window_ms: float = 80.0) -> PeakAcceleration:
    """Pitch acceleration at the extremum of the body pitch (see the module notes).

    Parameters
    ----------
    t_ms : numpy.ndarray, shape (n,)
        Frame times (ms from the onset), increasing.
    mean_pitch_deg : numpy.ndarray, shape (n,)
        One-wingbeat running mean of the body pitch (deg; NaN near the ends), e.g.
        :func:`pipeline.analysis.summary.window_mean`.
    deflection_deg : float
        Signed deflection (+ nose up): the extremum sought is a maximum when positive.
    beat_t_ms, delta_phi_front_deg, delta_phi_back_deg : numpy.ndarray, shape (k,)
        Wingbeat front-flip times and stroke-angle changes.
    period_ms : float
        Wingbeat period.
    window_ms : float
        The extremum is sought from the onset to this long after it.

    Raises
    ------
    ValueError
        No deflection, or too few samples around the extremum for the fit.
    """
    t = np.asarray(t_ms, float)
    p = np.asarray(mean_pitch_deg, float)
    if not np.isfinite(deflection_deg) or deflection_deg == 0:
        raise ValueError("no pitch deflection")
    sign = 1.0 if deflection_deg > 0 else -1.0
    after = (t >= 0) & (t <= window_ms) & np.isfinite(p)
    if not after.any():
        raise ValueError("no body pitch after the onset")
    i = np.flatnonzero(after)[np.argmax(sign * p[after])]
    near = (np.abs(t - t[i]) <= period_ms) & np.isfinite(p)
    if near.sum() < 5:
        raise ValueError("too few frames around the pitch extremum for a quadratic fit")
    x = t[near] - t[i]
    a, b, _ = np.polyfit(x, p[near], 2)
    t_ext = float(t[i] - b / (2 * a)) if a != 0 else float(t[i])
    if not abs(t_ext - t[i]) <= period_ms:
        t_ext = float(t[i])
    accel = float(np.radians(2 * a) * 1e6)  # deg/ms² → rad/s²
    tb = np.asarray(beat_t_ms, float)
    k = int(np.clip(np.searchsorted(tb, t_ext, side="right") - 1, 0, len(tb) - 1))
    return PeakAcceleration(t_ext, accel, k, float(np.asarray(delta_phi_front_deg)[k]),
                            float(np.asarray(delta_phi_back_deg)[k]), float(period_ms))
