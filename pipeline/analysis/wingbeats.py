"""Wingbeats from the stroke angles: front flips, front and back stroke angle per beat."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import find_peaks

from ..tables import sweep_deg

__all__ = ["Wingbeats", "find_wingbeats"]


@dataclass(frozen=True)
class Wingbeats:
    """One entry per wingbeat (front flip to next front flip).

    Attributes
    ----------
    start, stop : numpy.ndarray of int, shape (n,)
        Frame indices of the beat's front flip and of the next one.
    t_ms : numpy.ndarray, shape (n,)
        Time of the beat's front flip (ms, 0 = onset).
    phi_front, phi_back : dict of str to numpy.ndarray, shape (n,)
        ``left``, ``right``, ``mean`` (deg): the stroke angle at the beat's front flip (the
        minimum within a quarter period of it; not the minimum over the whole beat, which
        would take the descent into the next flip when φ_front is falling) and the maximum
        between the two flips.
    """

    start: np.ndarray
    stop: np.ndarray
    t_ms: np.ndarray
    phi_front: dict
    phi_back: dict

    def __len__(self) -> int:
        return len(self.start)

    def means(self, x: np.ndarray) -> np.ndarray:
        """Mean of a per-frame series over each beat (NaN-aware; NaN for a beat without data).

        Parameters
        ----------
        x : numpy.ndarray, shape (n_frames,)

        Returns
        -------
        numpy.ndarray, shape (n_beats,)
        """
        x = np.asarray(x, float)
        return np.array([np.nanmean(x[a:b]) if np.isfinite(x[a:b]).any() else np.nan
                         for a, b in zip(self.start, self.stop, strict=True)])


def find_wingbeats(t_ms: np.ndarray, left_deg: np.ndarray, right_deg: np.ndarray,
                   freq_hz: float = 250.0) -> Wingbeats:
    """Front flips (minima of the two wings' mean stroke angle) and per-beat extremes.

    Parameters
    ----------
    t_ms : numpy.ndarray, shape (n,)
    left_deg, right_deg : numpy.ndarray, shape (n,)
        Stroke angles (deg), NaN where not measured (a wing missing uses the other); wrapped
        or not (read in the range of a wing's sweep, :func:`pipeline.tables.sweep_deg`, as
        are the per-beat angles returned).
    freq_hz : float
        Expected wingbeat frequency: minima closer than half a period are one flip.
    """
    left_deg, right_deg = sweep_deg(left_deg), sweep_deg(right_deg)
    both = np.vstack([left_deg, right_deg])
    n_fin = np.isfinite(both).sum(0)
    # the mean of the wings measured (NaN where neither is)
    stroke = np.where(n_fin > 0, np.nansum(both, 0) / np.maximum(n_fin, 1), np.nan)
    fin = np.isfinite(stroke)
    if fin.sum() < 4:
        raise ValueError("too few frames with a stroke angle to find wingbeats")
    dt = np.nanmedian(np.diff(t_ms))
    filled = np.interp(np.arange(len(stroke)), np.flatnonzero(fin), stroke[fin])
    period = 1000.0 / freq_hz / dt
    flips, _ = find_peaks(-filled, distance=max(1, int(0.5 * period)),
                          prominence=20.0)
    start, stop = flips[:-1], flips[1:]
    quarter = max(1, round(0.25 * float(np.median(np.diff(flips))))) if len(flips) > 1 else 1
    front, back = {}, {}
    for key, s in (("left", left_deg), ("right", right_deg), ("mean", stroke)):
        s = np.asarray(s, float)
        f, b = np.full(len(start), np.nan), np.full(len(start), np.nan)
        for k, (a, z) in enumerate(zip(start, stop, strict=True)):
            seg = s[a:z]
            near = s[max(0, a - quarter):a + quarter + 1]
            if np.isfinite(seg).mean() >= 0.8 and np.isfinite(near).mean() >= 0.8:
                f[k], b[k] = np.nanmin(near), np.nanmax(seg)
        front[key], back[key] = f, b
    return Wingbeats(start=start, stop=stop, t_ms=np.asarray(t_ms, float)[start],
                     phi_front=front, phi_back=back)
