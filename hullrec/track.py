"""From per-frame parts to 12-DOF kinematics over a movie.

Steps (all vectorised over frames; lab frame, mm, radians inside):

1. **Head and tail**: the long axis is made continuous from frame to frame, then each run of
   frames takes the sign its frames vote for: the reading under which the wings' lines meet
   the movie's hinges (:meth:`hullrec.reconstruct.FrameReconstructor.orient`), or without
   hinges the one that puts the wing roots anterior of the body centroid (the hinges sit on
   the thorax, ahead of the centroid).
2. **Body frame**: ``x_b`` the signed axis, ``z_b`` the dorsal direction (from the pin, or
   from the wings' plane of symmetry) orthogonalised, made continuous and each run signed
   so that the wing roots are dorsal, ``y_b = z_b × x_b``; body angles by
   :func:`hullrec.angles.body_angles`.
   The wing side on the ``+y_b`` side of the sagittal plane is the left wing, in every frame, so
   wing identity follows the body and cannot swap.
3. **Body cleaning**: the body position and the body frame's axes (not its Euler angles,
   which swing by 180° near ±90° pitch) are filtered (Hampel; for position and long axis a
   running median over ``body_median_ms`` of measured frames, :func:`running_median`: what
   joins the body for a few frames at a time, such as two wings overlapping beside it at a
   stroke reversal, is rejected rather than spread; gaps up to ``max_gap_frames``
   interpolated and flagged ``filled``; zero-phase Butterworth ``sosfiltfilt``; the dorsal
   side of frames whose axis and position were measured over longer gaps, up to
   :func:`lowpass_gap`); a frame
   whose body hull holds far more or fewer voxels than the frames around it (Hampel on the
   log of the count: two overlapping wings joined the body, or it lost a part) is
   interpolated too, where the gap can be bridged, and its wings are read in the
   interpolated body frame.
4. **Hinges and wing vectors**: the hinges are body-fixed points, one per wing (given, or
   found for the whole movie as the point closest to all the wing's span lines, each through
   the tip along the wing's principal axis, in body coordinates, outlying lines trimmed);
   span = hinge → tip; chord = the wing's chord direction orthogonalised to the span, signed
   so that the leading edge is dorsal (``0 < η < 180°``); wing angles by
   :func:`hullrec.angles.wing_angles`.
5. **Wing cleaning**: a wing almost lost from the hull, whose tip is much nearer its hinge
   than usual, or whose wing model fits the silhouettes much worse than usual, is not
   measured (NaN); the stroke is read in the wing's sweep (−90° to 270°, where it is
   continuous), the wing pitch unwrapped against the median of its last values
   (:func:`unwrap_robust`); Hampel and local-trend outlier rejection; gaps up to
   ``max_gap_frames`` interpolated (a cubic spline kept within the range measured around
   it) and flagged ``filled``; Savitzky–Golay smoothing on each run of measured frames.
6. **Views** (when the frames say how the cameras saw the fly): a part measured while some
   camera's image cut it or did not hold it is ``partial``; a part not measured because too
   few cameras' images held it is ``unseen`` rather than ``missing``.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import interpolate, signal

from .angles import body_angles, stroke_plane_rotation, wing_angles
from .config import ReconstructionConfig
from .parts import FrameParts

__all__ = [
    "Kinematics",
    "choose_by_continuity",
    "direction_outliers",
    "fit_hinge",
    "hampel",
    "leading_edge_prior",
    "lowpass_gap",
    "running_median",
    "track",
    "trend_outliers",
    "unwrap_robust",
]


@dataclass(frozen=True, eq=False)
class Kinematics:
    """12-DOF kinematics of a movie, radians and mm, lab frame (z up).

    Attributes
    ----------
    position : numpy.ndarray, shape (n, 3)
    yaw, pitch, roll : numpy.ndarray, shape (n,)
        ``yaw`` unwrapped (wrap it for files).
    wings : dict
        ``{"left": (phi, theta, eta), "right": (...)}``, arrays of shape (n,).
    quality : dict of str to numpy.ndarray of str
        ``body``, ``left``, ``right``: ``"measured"``, ``"partial"`` (measured with a camera's
        view cut or out), ``"filled"``, ``"missing"`` or ``"unseen"`` (not measured: outside
        all but one camera's image); the pipeline adds ``"suspect"``.
    counts : dict of str to numpy.ndarray of int
        Voxels of ``body``, ``left``, ``right`` per frame.
    hinges : dict of str to numpy.ndarray, shape (3,)
        Hinges in body coordinates relative to the body centroid (mm).
    span_mm : dict of str to float
        Median hinge-to-tip distance of each wing.
    filled : dict of str to int
        Frames filled by interpolation per part.
    agreement : numpy.ndarray, shape (n, n_cams), optional
        Self-check: each camera's agreement (Dice, 0..1) between its silhouette and the fitted
        model projected back (:mod:`hullrec.selfcheck`); None until it has been run.
    views : numpy.ndarray of str, shape (n, n_cams), optional
        Each camera's view of the body per frame (:data:`hullrec.reconstruct.VIEWS`), as the
        pipeline found it; None when not recorded.
    turned : numpy.ndarray of bool, shape (n,), optional
        Frames whose own dorsal side left the frames around it (:func:`direction_outliers`):
        their roll is interpolated, and their wings were read about hinges that frame's
        own body frame placed (the pipeline reads them again in the tracked one).
    flipped : numpy.ndarray of bool, shape (n,), optional
        Frames whose own reading came out reversed, head to tail or dorsal to ventral, where
        the movie as a whole decided the other way (the per-frame orientation is read from
        the wings alone, and at a stroke reversal, with the wings together behind the body,
        they can point either way): their wings were fitted about hinges placed by the
        reversed frame, up to twice the hinges' distance from the centroid off (the pipeline
        reads them again in their own frame, turned the movie's way).
    """

    position: np.ndarray
    yaw: np.ndarray
    pitch: np.ndarray
    roll: np.ndarray
    wings: dict
    quality: dict
    counts: dict
    hinges: dict
    span_mm: dict
    filled: dict
    agreement: np.ndarray | None = None
    views: np.ndarray | None = None
    turned: np.ndarray | None = None
    flipped: np.ndarray | None = None


def _stack(parts: Sequence[FrameParts], get) -> np.ndarray:
    return np.array([get(p) for p in parts], dtype=float)


def _runs(valid: np.ndarray, max_gap: int) -> list[tuple[int, int]]:
    """(start, stop) of runs of valid frames, runs separated by more than ``max_gap``."""
    idx = np.flatnonzero(valid)
    if not len(idx):
        return []
    cuts = np.flatnonzero(np.diff(idx) > max_gap + 1)
    starts = np.r_[idx[0], idx[cuts + 1]]
    stops = np.r_[idx[cuts] + 1, idx[-1] + 1]
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


def _orient_axes(axis: np.ndarray, vote: np.ndarray, max_gap: int, memory: int = 5,
                 outlier_deg: float = 45.0) -> np.ndarray:
    """Continuous axis signs, each run signed by the median of its votes.

    Each frame takes the sign nearest to a reference, the mean of the last ``memory`` frames
    that agreed with it within ``outlier_deg``: a frame far off (a wrong estimate) gets a
    sign but does not become the reference, so one bad frame cannot turn the rest of a run.
    """
    out = axis.copy()
    valid = np.isfinite(axis).all(1)
    cos_out = np.cos(np.radians(outlier_deg))
    for a, b in _runs(valid, max_gap):
        idx = np.flatnonzero(valid[a:b]) + a
        recent: list[np.ndarray] = []
        for i in idx:
            if recent:
                ref = np.mean(recent, axis=0)
                ref /= max(np.linalg.norm(ref), 1e-12)
                c = float(np.dot(out[i], ref))
                if c < 0:
                    out[i] = -out[i]
                if abs(c) < cos_out:
                    continue
            recent = [*recent[-(memory - 1):], out[i]] if memory > 1 else [out[i]]
        v = vote[idx] * np.sign(np.sum(out[idx] * axis[idx], 1))
        v = v[np.isfinite(v)]
        if len(v) and np.median(v) < 0:
            out[idx] = -out[idx]
    return out


def fit_hinge(tips: np.ndarray, dirs: np.ndarray, trim: float = 3.0) -> np.ndarray:
    """Point closest (least squares) to lines ``tip + t·dir`` (body coordinates, mm).

    Lines farther than ``trim`` × the median distance are dropped and the fit repeated.
    """
    ok = np.isfinite(tips).all(1) & np.isfinite(dirs).all(1)
    t, d = tips[ok], dirs[ok] / np.linalg.norm(dirs[ok], axis=1, keepdims=True)
    if len(t) < 3:
        return np.full(3, np.nan)
    keep = np.ones(len(t), bool)
    for _ in range(3):
        proj = np.eye(3)[None] - d[keep, :, None] * d[keep, None, :]
        h = np.linalg.lstsq(proj.sum(0), np.einsum("nij,nj->i", proj, t[keep]), rcond=None)[0]
        r = t - h
        dist = np.linalg.norm(r - np.sum(r * d, 1, keepdims=True) * d, axis=1)
        new = dist <= trim * max(np.median(dist[keep]), 1e-6)
        if np.array_equal(new, keep):
            break
        keep = new
    return h


def hampel(x: np.ndarray, half_window: int, sigmas: float,
           min_sd: float = 1e-9) -> np.ndarray:
    """Outliers of a series (NaN-aware): farther than ``sigmas`` robust SDs (at least
    ``min_sd``) from the median of the ``2·half_window + 1`` frames around them."""
    n = len(x)
    if n < 3 or half_window < 1:
        return np.zeros(n, bool)
    pad = np.pad(x, half_window, constant_values=np.nan)
    win = np.lib.stride_tricks.sliding_window_view(pad, 2 * half_window + 1)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN windows
        med = np.nanmedian(win, axis=1)
        mad = 1.4826 * np.nanmedian(np.abs(win - med[:, None]), axis=1)
    with np.errstate(invalid="ignore"):
        return np.abs(x - med) > sigmas * np.maximum(mad, min_sd) + 1e-12


def direction_outliers(v: np.ndarray, half_window: int, sigmas: float,
                       min_sd_deg: float = 1.0) -> np.ndarray:
    """Frames whose unit vector leaves the frames around it.

    Each vector's angle from the median direction of the ``2·half_window + 1`` frames around
    it (componentwise median, normalised: a run of bad frames shorter than ``half_window``
    does not move it); the outliers lie more than ``sigmas`` robust SDs of that angle, over
    the series, above its median (the SD taken as at least ``min_sd_deg``).

    Parameters
    ----------
    v : numpy.ndarray, shape (n, 3)
        Unit vectors, NaN where unknown.
    half_window : int
    sigmas : float

    Returns
    -------
    numpy.ndarray of bool, shape (n,)
    """
    n = len(v)
    if n < 3:
        return np.zeros(n, bool)
    pad = np.pad(v, ((half_window, half_window), (0, 0)), constant_values=np.nan)
    win = np.lib.stride_tricks.sliding_window_view(pad, 2 * half_window + 1, axis=0)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN windows
        ref = _unit(np.nanmedian(win, axis=-1))
        angle = np.degrees(np.arccos(np.clip(np.sum(v * ref, 1), -1.0, 1.0)))
    fin = np.isfinite(angle)
    if fin.sum() < 3:
        return np.zeros(n, bool)
    med = float(np.median(angle[fin]))
    sd = max(1.4826 * float(np.median(np.abs(angle[fin] - med))), min_sd_deg)
    return fin & (np.where(fin, angle, 0.0) > med + sigmas * sd)


def trend_outliers(x: np.ndarray, half_window: int, sigmas: float,
                   rounds: int = 5) -> np.ndarray:
    """Outliers of a smooth series (NaN-aware), judged against its local trend.

    Each frame is compared with the quadratic fitted to the ``2·half_window`` frames around it
    (not itself; not the first and last ``half_window`` frames): a frame is an outlier when
    its residual exceeds ``sigmas`` robust SDs of all the residuals. Beside a gap it is
    compared with the quadratic through the frames within ``2·half_window``, against twice
    the threshold; where those all lie on one side, against the threshold times how much
    farther such a one-sided extrapolation runs from the series than the two-sided fit does
    (the ratio of their median absolute residuals over the frames that have both, at least
    2), measured on the series itself: near a fast stroke's reversal a one-sided quadratic
    runs several times farther off, and at twice the threshold the good frames beside a gap
    there were taken for outliers, which widened the gap past what can be filled.
    Unlike :func:`hampel`, whose spread is that of the values in the window, this holds where
    the series moves fast (a stroke reversal). Outliers are taken one per neighbourhood (the
    largest) and the rest judged again without them, up to ``rounds`` times, so that one bad
    frame does not condemn its neighbours; at the end each is judged once more against the
    frames kept.

    Parameters
    ----------
    x : numpy.ndarray, shape (n,)
    half_window : int
        Neighbours on each side.
    sigmas : float
        Threshold in robust SDs (1.4826 × the median absolute residual, all frames in).

    Returns
    -------
    numpy.ndarray of bool, shape (n,)
    """
    n, h = len(x), half_window
    bad = np.zeros(n, bool)
    if n < 2 * h + 1 or h < 1:
        return bad
    x = np.asarray(x, dtype=float)

    def residuals(kept, half, side, only=None):
        """Each frame of ``x`` less the quadratic through its neighbours in ``kept`` within
        ``half`` frames (at least ``side`` on each side, four in all; with ``only``,
        ``"before"`` or ``"after"``, the neighbours on that side alone)."""
        t = np.r_[np.arange(-half, 0), np.arange(1, half + 1)].astype(float)
        basis = np.stack([np.ones_like(t), t, t * t])      # (3, 2 half)
        win = np.lib.stride_tricks.sliding_window_view(
            np.pad(kept, half, constant_values=np.nan), 2 * half + 1)
        nb = np.delete(win, half, axis=1)                   # (n, 2 half) neighbours
        if only is not None:
            nb[:, slice(half, None) if only == "before" else slice(None, half)] = np.nan
        m = np.isfinite(nb)
        enough = (m[:, :half].sum(1) >= side) & (m[:, half:].sum(1) >= side) & \
            (m.sum(1) >= 4) & np.isfinite(x)
        r = np.full(n, np.nan)
        if enough.any():
            mw = m[enough].astype(float)
            a = np.einsum("nk,ik,jk->nij", mw, basis, basis)
            b = np.einsum("nk,ik,nk->ni", mw, basis, np.where(m[enough], nb[enough], 0.0))
            r[enough] = x[enough] - np.linalg.solve(a, b[..., None])[:, 0, 0]
        return r

    def two_sided(kept):
        r = residuals(kept, h, max(1, h - 1))
        # not the ends: a one-sided window leaves the cubic term of the motion in the residual
        r[:h] = r[n - h:] = np.nan
        return r

    # how much farther a one-sided extrapolation of this series runs than the two-sided fit,
    # on the frames that have both (every frame in)
    r_all = two_sided(x)
    both = np.isfinite(r_all)
    ahead = np.concatenate([residuals(x, 2 * h, 0, only)[both] for only in ("before", "after")])
    ahead = ahead[np.isfinite(ahead)]
    spread = float(np.median(np.abs(r_all[both]))) if both.any() else 0.0
    scale = max(2.0, float(np.median(np.abs(ahead))) / spread) if len(ahead) and spread > 0 \
        else 2.0

    def judged(kept):
        """Residuals in units of the threshold: two-sided where the frame has neighbours on
        both sides, else from the wider window (a frame beside a gap, where a wing being
        lost leaves bad frames) against twice the threshold, or ``scale`` × the threshold
        where all its neighbours there lie on one side."""
        r = two_sided(kept)
        win = np.lib.stride_tricks.sliding_window_view(
            np.pad(np.isfinite(kept), 2 * h), 4 * h + 1)
        lone = ~win[:, :2 * h].any(1) | ~win[:, 2 * h + 1:].any(1)
        one = residuals(kept, 2 * h, 0) / np.where(lone, scale, 2.0)
        one[:h] = one[n - h:] = np.nan
        return np.where(np.isfinite(r), r, one)

    limit = None
    for _ in range(rounds):
        r = judged(np.where(bad, np.nan, x))
        r[bad] = np.nan
        if not np.isfinite(r).any():
            break
        if limit is None:  # the spread of the residuals, once, with every frame in
            limit = sigmas * max(1.4826 * np.nanmedian(np.abs(r)), 1e-9)
        z = np.where(np.isfinite(r), np.abs(r), 0.0)
        peak = z == np.max(np.lib.stride_tricks.sliding_window_view(
            np.pad(z, h), 2 * h + 1), axis=1)
        new = peak & (z > limit)
        if not new.any():
            break
        bad |= new
    if bad.any():  # a good frame beside two bad ones can be taken first: judged again
        r = residuals(np.where(bad, np.nan, x), h, 1)
        bad &= ~(np.abs(r) <= limit)
    return bad


def _fill(x: np.ndarray, max_gap: int, context: int = 8,
          wide: tuple[int, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Interpolate interior NaN gaps up to ``max_gap`` frames; returns (x, filled).

    Each gap is bridged by a cubic spline through up to ``context`` measured frames on either
    side, so that a gap at a stroke reversal is filled with a turning point rather than
    flattened (a monotone interpolant would cut the reversal short). The spline is kept within
    the range of the values measured up to ``4 · context`` frames either side of the gap
    (about a wingbeat at high-speed frame rates): where the frames next to a gap are off by a
    few degrees, its cubic can overshoot a reversal by tens of degrees.

    With ``wide = (long_gap, ok)`` (``ok`` of shape (n,), bool) a gap whose every frame is
    ``ok`` is bridged up to ``long_gap`` frames, as long as the gaps around it closer than
    ``context`` frames, which the spline would rest on, span no more than that together: a
    longer run of bad readings whose middle frames were not caught would otherwise be bridged
    through them.
    """
    x = x.copy()
    bad = ~np.isfinite(x)
    filled = np.zeros(len(x), bool)
    if not bad.any() or bad.all():
        return x, filled
    d = np.diff(np.r_[0, bad.astype(int), 0])
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    good = np.flatnonzero(~bad)
    longest = np.full(len(starts), max_gap)
    if wide is not None:
        # each gap's cluster (gaps closer together than the spline's context) and its span
        head = np.r_[True, starts[1:] - stops[:-1] >= context]
        heads = np.flatnonzero(head)
        tails = np.r_[heads[1:], len(starts)] - 1
        span = (stops[tails] - starts[heads])[np.cumsum(head) - 1]
        ok = np.array([wide[1][a:b].all() for a, b in zip(starts, stops, strict=True)], bool)
        longest = np.where(ok & (span <= wide[0]), max(max_gap, wide[0]), max_gap)
    for a, b, most in zip(starts, stops, longest, strict=True):
        if a == 0 or b == len(x) or b - a > most:
            continue
        left = good[good < a][-context:]
        right = good[good >= b][:context]
        if len(left) < 2 or len(right) < 2:
            continue
        knots = np.r_[left, right]
        near = good[(good >= a - 4 * context) & (good < b + 4 * context)]
        x[a:b] = np.clip(interpolate.CubicSpline(knots, x[knots])(np.arange(a, b)),
                         x[near].min(), x[near].max())
        filled[a:b] = True
    return x, filled


def _smooth(x: np.ndarray, kind: str, fps: float, cutoff_hz: float = 0.0,
            window: int = 0, order: int = 2) -> np.ndarray:
    """Zero-phase smoothing on each finite run; runs too short for the filter stay raw."""
    out = x.copy()
    for a, b in _runs(np.isfinite(x), 0):
        seg = x[a:b]
        if kind == "butter":
            if cutoff_hz <= 0 or cutoff_hz >= 0.5 * fps:
                continue
            sos = signal.butter(2, cutoff_hz, fs=fps, output="sos")
            if len(seg) <= 3 * (2 * len(sos) + 1):
                continue
            out[a:b] = signal.sosfiltfilt(sos, seg)
        else:
            w = window | 1
            if w <= order or len(seg) < w:
                continue
            out[a:b] = signal.savgol_filter(seg, w, order)
    return out


def _sweep(phi: np.ndarray) -> np.ndarray:
    """Stroke angles (radians) in the wing's sweep, [-π/2, 3π/2): continuous there, since a
    wing cannot point across the body to the other side."""
    return np.mod(phi + np.pi / 2, 2 * np.pi) - np.pi / 2


def _unit(v):
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / np.linalg.norm(v, axis=-1, keepdims=True)


def lowpass_gap(max_gap: int, fps: float, cutoff_hz: float) -> int:
    """The longest gap a series low-passed at ``cutoff_hz`` can be bridged over.

    A series that keeps nothing faster than its cutoff is set by samples half the cutoff's
    period apart; a gap of ``g`` frames leaves its two neighbours ``g + 1`` frames apart, so
    the longest gap is ``fps / (2 cutoff) - 1`` frames (19 at 8 kHz and 200 Hz). :func:`track`
    bridges the dorsal side so far over frames whose axis and position were measured but
    whose own dorsal side turned away.

    Parameters
    ----------
    max_gap : int
        Frames: ``ReconstructionConfig.max_gap_frames``, the least returned.
    fps : float
        Frame rate (Hz).
    cutoff_hz : float
        The series' low-pass cut-off (Hz); without one (0, NaN) ``max_gap`` is returned.

    Returns
    -------
    int
        Frames.
    """
    if not (cutoff_hz > 0 and np.isfinite(cutoff_hz) and fps > 0 and np.isfinite(fps)):
        return int(max_gap)
    return max(int(max_gap), int(np.floor(fps / (2.0 * cutoff_hz))) - 1)


def running_median(x: np.ndarray, half_window: int, max_gap: int = 0) -> np.ndarray:
    """Running median of a series over ``2·half_window + 1`` of its measured frames.

    Each frame's window is itself and the ``half_window`` measured frames on either side:
    frames not measured (NaN) in gaps of up to ``max_gap`` frames are skipped, longer gaps
    part the series into runs filtered apart. The window holds as many frames on each side,
    shrinking at a run's ends (its first and last frames keep their own values), so that a
    series moving steadily comes back as it is, also beside a gap: a median of a window with
    fewer frames on one side would lag behind a ramp. A disturbance of at most
    ``half_window`` frames at a time is rejected whole (each frame takes the value of an
    undisturbed frame of its window, off by at most what the series moves over half the
    window), where a low-pass filter only spreads it over its neighbours.

    Parameters
    ----------
    x : numpy.ndarray, shape (n,)
        NaN where not measured; stays NaN there.
    half_window : int
        Measured frames on each side; 0 returns a copy.
    max_gap : int
        Longest gap (frames) skipped within a run.

    Returns
    -------
    numpy.ndarray, shape (n,)
    """
    x = np.asarray(x, dtype=float)
    out = x.copy()
    h = int(half_window)
    if h < 1:
        return out
    valid = np.isfinite(x)
    for a, b in _runs(valid, max_gap):
        idx = a + np.flatnonzero(valid[a:b])
        seg = x[idx]
        m = len(seg)
        k = min(h, (m - 1) // 2)
        res = seg.copy()
        if k >= 1:
            win = np.lib.stride_tricks.sliding_window_view(seg, 2 * k + 1)
            res[k:m - k] = np.median(win, axis=1)
        for i in range(k):  # the ends: windows shrunk to the frames there are
            res[i] = np.median(seg[:2 * i + 1])
            res[m - 1 - i] = np.median(seg[m - 1 - 2 * i:])
        out[idx] = res
    return out


def _clean(x, cfg, fps, kind, cutoff=0.0, window=0, trend=False, periodic=False,
           smooth=True, wide=None, median=0):
    """Hampel (and with ``trend`` :func:`trend_outliers`), with ``median`` a
    :func:`running_median` of that many measured frames each side, fill (``wide``: see
    :func:`_fill`), smooth (unless not ``smooth``) one series; returns (x, filled mask).
    A ``periodic`` series (an angle, radians) is unwrapped before, and again once its
    outliers are out: an
    outlier half a turn off shifts the unwrapping of every later frame by a turn, and a gap
    filled across such a shift would sweep a full turn."""
    x = unwrap_robust(x) if periodic else x.copy()
    half = cfg.hampel_window // 2 or 1
    x[hampel(x, half, cfg.hampel_sigmas)] = np.nan
    if trend:
        x[trend_outliers(x, half, cfg.hampel_sigmas)] = np.nan
    if periodic:
        x = unwrap_robust(x)
    if median:  # (before the gaps are filled: a gap is bridged from its neighbours as filtered)
        x = running_median(x, median, cfg.max_gap_frames)
    x, filled = _fill(x, cfg.max_gap_frames, wide=wide)
    if smooth:
        x = _smooth(x, kind, fps, cutoff, window, cfg.wing_polyorder)
    return x, filled


def track(parts: Sequence[FrameParts], fps: float, config: ReconstructionConfig | None = None,
          beta: float = np.pi / 4, hinges: dict | None = None,
          partial: np.ndarray | None = None, unseen: np.ndarray | None = None) -> Kinematics:
    """12-DOF kinematics from the parts of every frame (see the module notes).

    Parameters
    ----------
    parts : sequence of FrameParts
        One per frame (``FrameParts.missing()`` where nothing was measured).
    fps : float
    config : ReconstructionConfig, optional
    beta : float
        Stroke-plane angle (radians).
    hinges : dict, optional
        ``{"left": (3,), "right": (3,)}`` hinges in body coordinates (mm) when already known
        (:func:`hullrec.reconstruct.fit_hinges`); otherwise fitted here from the span lines.
    partial : numpy.ndarray of bool, shape (n, 3), optional
        Per frame, for the body and wing parts ``a`` and ``b``: measured although some
        camera's image cut it or did not hold it; such a measured part is ``"partial"``.
    unseen : numpy.ndarray of bool, shape (n, 3), optional
        The same parts not measurable in that frame because too few cameras' images held
        them; such a part, unless filled, is ``"unseen"`` instead of ``"missing"``.
    """
    cfg = config or ReconstructionConfig()
    n = len(parts)
    flags = {}
    for name, given in (("partial", partial), ("unseen", unseen)):
        f = np.zeros((n, 3), bool) if given is None else np.asarray(given, bool)
        if f.shape != (n, 3):
            raise ValueError(f"{name}: shape {f.shape}, expected ({n}, 3)")
        flags[name] = f
    centroid = _stack(parts, lambda p: p.centroid)
    axis = _stack(parts, lambda p: p.axis)
    dorsal = _stack(parts, lambda p: p.dorsal)
    normal = _stack(parts, lambda p: p.sag_normal)
    sides = {}
    for key in ("a", "b"):
        sides[key] = {f: _stack(parts, lambda p, k=key, f=f: getattr(getattr(p, k), f))
                      for f in ("tip", "axis", "root", "chord", "alt_chord")}
        for f in ("score", "alt_score"):
            sides[key][f] = np.array([getattr(getattr(p, key), f) for p in parts], float)
        sides[key]["count"] = np.array([getattr(p, key).count for p in parts])
        for name, f in flags.items():
            sides[key][name] = f[:, 1 if key == "a" else 2]
    body_count = np.array([p.body_count for p in parts])

    # 1. head and tail: wing roots are anterior of the centroid
    roots = np.stack([sides[k]["root"] - centroid for k in ("a", "b")])
    with warnings.catch_warnings(), np.errstate(invalid="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)  # frames without wings
        vote = np.nanmean(np.sum(roots * axis[None], -1), axis=0) if n else np.zeros(0)
    # where the hinges are known, the wings' lines meeting them vote instead
    hinge_vote = np.array([p.axis_vote for p in parts], float)
    vote = np.where(np.isfinite(hinge_vote), hinge_vote, vote)
    xb = _unit(_orient_axes(axis, vote, 3 * cfg.max_gap_frames))
    # 2. body frame; the dorsal side is continuous too, each run signed by the wing roots
    # (hinges are dorsal) and, where there is one, the pin
    zb = _unit(dorsal - np.sum(dorsal * xb, 1, keepdims=True) * xb)
    pin = np.array([p.pin_found for p in parts], bool)
    with warnings.catch_warnings(), np.errstate(invalid="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        up = np.nanmean(np.sum(roots * zb[None], -1), axis=0) if n else np.zeros(0)
    hinge_vote = np.array([p.dorsal_vote for p in parts], float)
    up = np.where(np.isfinite(hinge_vote), hinge_vote, up)
    up = np.where(pin, 1.0, up)  # the pin is on the dorsal side
    zb = _orient_axes(zb, up, 3 * cfg.max_gap_frames)
    yb = np.cross(zb, xb)
    rot = np.stack([xb, yb, zb], axis=-1)
    body_ok = np.isfinite(rot).all((1, 2)) & np.isfinite(centroid).all(1)
    # frames read the other way round than the movie (their wings fitted about hinges that
    # reversed frame placed)
    with np.errstate(invalid="ignore"):
        flipped = body_ok & ((np.sum(axis * xb, 1) < 0) | (np.sum(dorsal * zb, 1) < 0))
    a_is_left = np.sum(normal * yb, 1) > 0
    wing = {}
    for side in ("left", "right"):
        pick = a_is_left if side == "left" else ~a_is_left
        wing[side] = {f: np.where(pick[:, None] if sides["a"][f].ndim == 2 else pick,
                                  sides["a"][f], sides["b"][f])
                      for f in ("tip", "axis", "root", "chord", "alt_chord", "count",
                                "score", "alt_score", "partial", "unseen")}
    # 3. the body cleaned and smoothed. A hull whose body holds far more (or fewer) voxels
    # than in the frames around it has something else in it (two overlapping translucent
    # wings look as dark as the body) or lost a part: its body is interpolated from the
    # frames around it
    quality, filled_count = {}, {}
    # (on the log of the count, measured frames only; its robust SD taken as at least 2 %,
    # about what voxelisation alone moves a hull's volume by from frame to frame)
    with np.errstate(divide="ignore"):
        logc = np.where(body_ok & (body_count > 0), np.log(np.maximum(body_count, 1)), np.nan)
    odd = hampel(logc, 2 * cfg.max_gap_frames, cfg.hampel_sigmas, min_sd=0.02) & body_ok
    for a, b in _runs(odd | ~body_ok, 0):  # only where the gap can be bridged
        if a == 0 or b == n or b - a > cfg.max_gap_frames:
            odd[a:b] = False
    body_filled = np.zeros(n, bool)
    # Smooth the body frame's axes rather than Euler angles: yaw and roll swing by 180° as the
    # pitch nears ±90°, which no filter of the angles themselves can follow.
    out_body = []
    # a frame whose own dorsal side leaves the frames around it is a reading gone wrong (no
    # pin: a wing lost from the hull breaks the wings' symmetry; the test is the same whatever
    # gave the side, a pin too), not a roll: its dorsal side is left out and interpolated, its
    # wings read in the interpolated frame (a run too long to bridge is left missing, body and
    # wings: its own reading is wrong, and there is no other frame to read it in)
    turned = direction_outliers(np.where((body_ok & ~odd)[:, None], zb, np.nan),
                                2 * cfg.max_gap_frames, cfg.hampel_sigmas)
    ok3 = (body_ok & ~odd)[:, None]
    ok3z = (body_ok & ~odd & ~turned)[:, None]
    series = [np.where(odd[:, None], np.nan, centroid)[:, k] for k in range(3)] + \
        [np.where(ok3, xb, np.nan)[:, k] for k in range(3)] + \
        [np.where(ok3z, zb, np.nan)[:, k] for k in range(3)]
    # the dorsal side of frames whose axis and position were measured (it turned away, or is
    # an outlier) is bridged as far as the roll's low-pass allows: those frames are read in
    # the interpolated frame
    roll_wide = (lowpass_gap(cfg.max_gap_frames, fps, cfg.roll_cutoff_hz), body_ok & ~odd)
    # position and long axis: first a running median, which rejects what joins the body for
    # a few frames at a time (two wings overlapping beside it at a stroke reversal, as dark as
    # the body, turn one view's silhouette axis), where the low-pass would only spread it
    half = round(0.5e-3 * cfg.body_median_ms * fps)
    for k, x in enumerate(series):
        cut = cfg.roll_cutoff_hz if k >= 6 else cfg.body_cutoff_hz
        x, f = _clean(x, cfg, fps, "butter", cutoff=cut, wide=roll_wide if k >= 6 else None,
                      median=half if k < 6 else 0)
        body_filled |= f
        out_body.append(x)
    pos = np.column_stack(out_body[:3])
    xs = _unit(np.column_stack(out_body[3:6]))
    zs = np.column_stack(out_body[6:9])
    zs = _unit(zs - np.sum(zs * xs, 1, keepdims=True) * xs)
    rs = np.stack([xs, np.cross(zs, xs), zs], axis=-1)
    fin = np.isfinite(rs).all((1, 2))
    yaw_s, pitch_s, roll_s = (np.where(fin, a, np.nan) for a in body_angles(
        np.where(fin[:, None, None], rs, np.eye(3))))
    yaw_s[fin] = np.unwrap(yaw_s[fin])
    body_missing = ~np.isfinite(pitch_s)
    quality["body"] = _quality(body_missing, body_filled | ~body_ok, flags["partial"][:, 0],
                               flags["unseen"][:, 0])
    filled_count["body"] = int(np.sum((~body_ok | odd | turned) & ~body_missing))
    # the wings are read in the frame's own body frame, but in the interpolated one where its
    # body was not to be trusted
    swap = (odd | turned) & fin & np.isfinite(pos).all(1)
    # (a frame turned away with no interpolated body frame has none to read its wings in)
    framed = body_ok & ~(turned & ~swap)
    frame = np.where(swap[:, None, None], rs, rot)
    centre = np.where(swap[:, None], pos, centroid)
    # 4. hinges in body coordinates
    rt = np.transpose(frame, (0, 2, 1))
    found, span_mm, wing_angle, phi_clean = {}, {}, {}, {}
    bw = max(3, round(cfg.wing_window_ms * 1e-3 * fps))
    r_sp = stroke_plane_rotation(np.where(framed[:, None, None], frame, np.eye(3)), beta)
    for side in ("left", "right"):
        w = wing[side]
        tip_b = np.einsum("nij,nj->ni", rt, w["tip"] - centre)
        dir_b = np.einsum("nij,nj->ni", rt, w["axis"])
        counts = w["count"]
        med = np.median(counts[counts > 0]) if np.any(counts > 0) else 0
        ok = framed & (counts >= max(1, cfg.min_wing_fraction * med)) & \
            np.isfinite(tip_b).all(1)
        h = (np.asarray(hinges[side], dtype=float) if hinges is not None else
             fit_hinge(np.where(ok[:, None], tip_b, np.nan), dir_b))
        found[side] = h
        hinge_lab = centre + np.einsum("nij,j->ni", frame, h)
        span = w["tip"] - hinge_lab
        length = np.linalg.norm(span, axis=1)
        span_mm[side] = float(np.nanmedian(length[ok])) if ok.any() else float("nan")
        ok &= length >= cfg.min_span_fraction * span_mm[side]
        # a tip off the wing leaves no wing model that matches the silhouettes
        fitted = np.isfinite(w["score"]) & ok
        if fitted.any():
            ok &= ~(w["score"] < cfg.min_wing_score * np.median(w["score"][fitted]))
        s = _unit(span)
        etas = []
        for key in ("chord", "alt_chord"):
            c = _unit(w[key] - np.sum(w[key] * s, 1, keepdims=True) * s)
            fin = ok & np.isfinite(c).all(1)
            phi, theta, eta = wing_angles(np.where(ok[:, None], s, [1.0, 0, 0]),
                                          np.where(fin[:, None], c, [0, 0, 1.0]), r_sp, side)
            # leading edge dorsal: eta in (0, 180)
            etas.append(np.where(fin, np.where(eta < 0, eta + np.pi, eta), np.nan))
        cand = np.column_stack(etas)
        score = np.column_stack([w["score"], w["alt_score"]])
        # the stroke's outliers are taken out here, before the pitch is chosen: the prior
        # reads its rate, and one stroke outlier at a reversal turns that rate round and with
        # it the prior on a correct candidate. It lives in the wing's sweep, [-90°, 270°): a
        # wing cannot point across the body to the other side, so read there it is
        # continuous and needs no unwrapping (which across a gap in a fast stroke cannot
        # tell which way it went round)
        phi_clean[side] = _clean(_sweep(np.where(ok, phi, np.nan)), cfg, fps, "savgol",
                                 window=bw, trend=True, smooth=False)
        prior = leading_edge_prior(cand, phi_clean[side][0], cfg.leading_edge_weight)
        pick = choose_by_continuity(cand, score, weight=cfg.continuity_weight, prior=prior,
                                    jump=cfg.jump_weight, curvature=cfg.curvature_weight,
                                    max_gap=cfg.max_gap_frames)
        eta = np.take_along_axis(cand, pick[:, None], 1)[:, 0]
        wing_angle[side] = [np.where(ok, a, np.nan) for a in (phi, theta, eta)]
        wing[side]["ok"] = ok

    # 5. cleaning (the body's was done above; the stroke's in step 4)
    wings_out = {}
    for side in ("left", "right"):
        _, theta, eta = wing_angle[side]
        x, fl = phi_clean[side]
        res = [_smooth(x, "savgol", fps, 0.0, bw, cfg.wing_polyorder)]
        # deviation is smooth through the reversals; the pitch turns too fast there for a
        # local quadratic, and its outliers are the Viterbi's business
        for a, trend, turn in ((theta, True, False), (eta, False, True)):
            x, f = _clean(a, cfg, fps, "savgol", window=bw, trend=trend, periodic=turn)
            res.append(x)
            fl = fl | f
        wings_out[side] = tuple(res)
        missing = ~np.isfinite(res[0])
        # not measured, or an outlier: interpolated either way
        interpolated = (~wing[side]["ok"] | fl) & ~missing
        quality[side] = _quality(missing, interpolated, wing[side]["partial"],
                                 wing[side]["unseen"])
        filled_count[side] = int(np.sum(interpolated))
    counts = {"body": body_count, "left": wing["left"]["count"],
              "right": wing["right"]["count"]}
    return Kinematics(position=pos, yaw=yaw_s, pitch=pitch_s, roll=roll_s, wings=wings_out,
                      quality=quality, counts=counts, hinges=found, span_mm=span_mm,
                      filled=filled_count, turned=turned, flipped=flipped)


def _quality(missing, filled, partial, unseen) -> np.ndarray:
    """``measured``, ``partial``, ``filled``, ``missing`` or ``unseen`` per frame."""
    return np.where(missing, np.where(unseen, "unseen", "missing"),
                    np.where(filled, "filled", np.where(partial, "partial", "measured")))


def leading_edge_prior(eta: np.ndarray, phi: np.ndarray, weight: float) -> np.ndarray:
    """Cost (radians) of wing-pitch candidates whose leading edge trails the stroke.

    In flapping flight the leading edge leads: η > 90° while φ grows (back stroke), η < 90°
    while it falls (forward stroke). A candidate on the wrong side costs ``weight`` in
    mid-stroke, fading to nothing at the reversals, where either side is normal.

    Parameters
    ----------
    eta : numpy.ndarray, shape (n, k)
        Candidates (radians).
    phi : numpy.ndarray, shape (n,)
        Stroke angle (radians), NaN where unknown; any range (it is read in the sweep's,
        -π/2 to 3π/2, where it is continuous).
    """
    fin = np.isfinite(phi)
    rate = np.zeros_like(phi)
    if fin.sum() >= 3:
        idx = np.flatnonzero(fin)
        rate[idx] = np.gradient(_sweep(phi[idx]), idx)
    ref = np.nanpercentile(np.abs(rate[fin]), 90) if fin.any() else 0.0
    strength = np.clip(np.abs(rate) / ref, 0, 1) if ref > 0 else np.zeros_like(rate)
    wrong = np.sign(eta - np.pi / 2) * np.sign(rate)[:, None] < 0
    return weight * wrong * strength[:, None]


def choose_by_continuity(candidates: np.ndarray, scores: np.ndarray,
                         weight: float = 10.0, prior: np.ndarray | None = None, *,
                         jump: float = 0.3, curvature: float = 2.0,
                         max_gap: int = 0) -> np.ndarray:
    """Pick one candidate per frame so that the series is smooth and fits well (Viterbi).

    The cost of a path is the sum over frames of ``weight × (best score − its score)``, the
    ``prior``, ``jump × |Δx|`` and ``curvature × |Δ²x|`` (the change of the per-frame rate).
    The second difference is what tells a true rotation from its mirror image: both may be
    smooth, but the mirror bends where the views' symmetry axis moves. Solved exactly by
    dynamic programming over pairs of consecutive choices (``k²`` states).

    Parameters
    ----------
    candidates : numpy.ndarray, shape (n, k)
        Candidate values per frame (radians), NaN where absent.
    scores : numpy.ndarray, shape (n, k)
        Their fit scores (higher is better; NaN = not scored).
    weight : float
        Radians of path cost worth one unit of score.
    prior : numpy.ndarray, shape (n, k), optional
        Further cost of each candidate (radians).
    jump, curvature : float
        Weights of the first and second differences (per radian).
    max_gap : int
        Frames without candidates up to this many are bridged (the frames on either side are
        neighbours of the path), so that a short gap does not make the path forget its past.

    Returns
    -------
    numpy.ndarray of int, shape (n,)
        Index of the chosen candidate (0 where a frame has none).
    """
    n = len(candidates)
    choice = np.zeros(n, int)
    have = np.isfinite(candidates)
    sc = np.where(np.isfinite(scores), scores, 0.0)
    best = np.max(np.where(have, sc, -np.inf), axis=1, keepdims=True)
    node = np.where(have, weight * (best - sc), np.inf)
    if prior is not None:
        node = node + np.where(have, prior, 0.0)

    def step(a, b):  # |a_i - b_j| as (k, k), inf where either is absent
        d = np.abs(a[:, None] - b[None, :])
        return np.where(np.isfinite(d), d, np.inf)

    for start, stop in _runs(have.any(1), max_gap):
        rows = start + np.flatnonzero(have[start:stop].any(1))
        c, nd = candidates[rows], node[rows]
        if len(rows) == 1:
            choice[rows[0]] = int(np.argmin(nd[0]))
            continue
        # cost[i, j]: best path ending with choice i now and j one frame before
        cost = nd[1][:, None] + nd[0][None, :] + jump * step(c[1], c[0])
        backs = []
        for t in range(2, len(rows)):
            # change of the per-frame rate (frames apart: 1, or more across a bridged gap)
            g1, g0 = rows[t] - rows[t - 1], rows[t - 1] - rows[t - 2]
            bend = np.abs((c[t][:, None, None] - c[t - 1][None, :, None]) / g1
                          - (c[t - 1][None, :, None] - c[t - 2][None, None, :]) / g0)
            total = cost[None, :, :] + curvature * np.where(np.isfinite(bend), bend, np.inf)
            back = np.argmin(total, axis=2)                      # (i, j) -> best l
            cost = (np.take_along_axis(total, back[..., None], 2)[..., 0]
                    + jump * step(c[t], c[t - 1]) + nd[t][:, None])
            backs.append(back)
        i, j = np.unravel_index(int(np.argmin(cost)), cost.shape)
        path = [int(i), int(j)]
        for back in reversed(backs):
            path.append(int(back[path[-2], path[-1]]))
        choice[rows] = path[::-1]
    return choice


def unwrap_robust(a: np.ndarray, memory: int = 3) -> np.ndarray:
    """Angles (radians, shape (n,), NaN allowed) unwrapped against the median of the last
    ``memory`` unwrapped values rather than the last one: each value takes the turn that
    brings it nearest that median. ``numpy.unwrap`` follows an outlier half a turn off and
    leaves every later frame a turn away from the ones before it, which then look like the
    outliers to any later test."""
    out = np.array(a, dtype=float)
    done: list[float] = []
    for i in np.flatnonzero(np.isfinite(out)):
        if done:
            ref = float(np.median(done[-memory:]))
            out[i] += 2 * np.pi * np.round((ref - out[i]) / (2 * np.pi))
        done.append(float(out[i]))
    return out

