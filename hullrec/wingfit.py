"""Wing rotation about its span, fitted to the 2D silhouettes.

A voxel hull of a thin wing is puffed up in thickness (most where no camera sees the wing
edge-on), so its shape says little about the wing's rotation about the span. The silhouettes
say much more: a wing nearly edge-on to a camera is a thin line there, face-on a wide ellipse.
Here the wing is a flat planform from root to tip that turns about its span
(:class:`Planform`): at each point of the span its chord (``chord_ratio`` × length at the
widest, tapering to the root and the tip by the planform's two exponents, an ellipse when
both are 0.5) lies ``leading_edge_fraction`` ahead of the span axis and the rest behind.
Each candidate rotation is projected into every camera (locally affine) and scored by how well
it matches the silhouette:

- *precision*: of the points spread over the candidate that fall clear of the body's (dark)
  silhouette, the share inside the fly's silhouette;
- *recall*: the share of the wing's own silhouette pixels (fly but not body, near the wing)
  that the candidate covers.

Where the candidate lies over the body's silhouette, or beyond the image's border, a camera
cannot tell whether the wing is there (nor where two translucent wings overlap, which look as
dark as the body): each camera's F1 counts in proportion to the share of the candidate it sees
clear of the body and inside the image, and the score is the weighted mean over the
cameras. (Points on the body counted as hits would let a candidate gain by turning into the
body in a camera looking along the span, a bias of several degrees towards 90° pitch at
mid-stroke.) Views where the wing has almost no pixels of its own count through precision
only. A coarse sweep over 360° (the planform sits behind
its span axis, so leading and trailing edge differ) is refined around its best.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numba
import numpy as np

from .angles import cross

__all__ = ["Planform", "fit_chord", "fit_chords", "fit_wing", "outline_mask", "posed_outline"]


@dataclass(frozen=True)
class Planform:
    """The wing model's planform, in units of its span (hinge to tip).

    The local chord at the span fraction ``u`` (0 at the hinge, 1 at the tip) is
    ``chord_ratio · u^a (1 - u)^b / max(u^a (1 - u)^b)``, ``a`` = ``base_exponent``,
    ``b`` = ``tip_exponent`` (a beta-function profile, as used for insect wing planforms; 0.5
    and 0.5 is an ellipse, a larger ``b`` a more pointed tip, a larger ``a`` a narrower base),
    and ``leading_edge_fraction`` of it lies ahead of the span axis (the hinge-to-tip line),
    the rest behind.

    Attributes
    ----------
    chord_ratio : float
        Widest chord over span.
    leading_edge_fraction : float
        Share of the local chord ahead of the span axis, 0..1.
    base_exponent, tip_exponent : float
        Exponents ``a`` and ``b`` of the profile (> 0).
    """

    chord_ratio: float = 0.28
    leading_edge_fraction: float = 0.4
    base_exponent: float = 0.5
    tip_exponent: float = 0.5

    def __post_init__(self):
        values = (self.chord_ratio, self.leading_edge_fraction, self.base_exponent,
                  self.tip_exponent)
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
            raise ValueError(f"planform numbers must be finite, got {values}")
        if self.chord_ratio <= 0 or not 0 <= self.leading_edge_fraction <= 1:
            raise ValueError("planform: chord_ratio must be > 0 and leading_edge_fraction "
                             f"in [0, 1], got {self.chord_ratio}, {self.leading_edge_fraction}")
        if self.base_exponent <= 0 or self.tip_exponent <= 0:
            raise ValueError("planform: the exponents must be > 0, got "
                             f"{self.base_exponent}, {self.tip_exponent}")

    def profile(self, u) -> np.ndarray:
        """Local chord over the widest chord (0..1) at span fractions ``u`` (any shape)."""
        u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        a, b = self.base_exponent, self.tip_exponent
        peak = (a / (a + b)) ** a * (b / (a + b)) ** b
        return u**a * (1 - u) ** b / peak

    def outline(self, length: float, n: int = 24) -> np.ndarray:
        """Closed outline ``(r, w)`` in mm for a span ``length``: ``r`` from the hinge along
        the span, ``w`` towards the leading edge; leading edge out, trailing edge back,
        shape (2 n, 2)."""
        r = length * (1 - np.cos(np.linspace(0.0, np.pi, n))) / 2
        c = self.chord_ratio * length * self.profile(r / length)
        lead = np.column_stack([r, self.leading_edge_fraction * c])
        trail = np.column_stack([r, -(1 - self.leading_edge_fraction) * c])[::-1]
        return np.vstack([lead, trail])

    def to_dict(self) -> dict:
        """Rounded values for ``reconstruction.json``."""
        return {k: round(float(getattr(self, k)), 4) for k in
                ("chord_ratio", "leading_edge_fraction", "base_exponent", "tip_exponent")}


def posed_outline(planform: Planform, root: np.ndarray, span: np.ndarray, chord: np.ndarray,
                  length: float, n: int = 24) -> np.ndarray:
    """The model wing's outline posed in space.

    Parameters
    ----------
    planform : Planform
    root : numpy.ndarray, shape (3,)
        Hinge (mm).
    span, chord : numpy.ndarray, shape (3,)
        Unit vectors along the span (hinge to tip) and across it towards the leading edge.
    length : float
        Hinge-to-tip length (mm).
    n : int
        Points along each edge.

    Returns
    -------
    numpy.ndarray, shape (2 n, 3)
        :meth:`Planform.outline` in the frame of ``root``, ``span`` and ``chord`` (mm).
    """
    plan = planform.outline(length, n)
    return np.asarray(root, float) + plan[:, :1] * np.asarray(span, float) + \
        plan[:, 1:] * np.asarray(chord, float)


def outline_mask(p: np.ndarray, outline: np.ndarray, roi) -> np.ndarray | None:
    """The projection of a closed outline, filled, on a window of a camera's image.

    Parameters
    ----------
    p : numpy.ndarray, shape (3, 4)
        The camera's projection matrix.
    outline : numpy.ndarray, shape (m, 3)
        Closed outline (mm, lab frame), e.g. :func:`posed_outline`.
    roi : (r0, r1, c0, c1)
        The window: pixel rows ``r0`` to ``r1`` and columns ``c0`` to ``c1`` (ends excluded).

    Returns
    -------
    numpy.ndarray of uint8, shape (r1 - r0, c1 - c0), or None
        1 on the pixels whose centres the projection covers (its vertices to 1/16 pixel),
        0 elsewhere; None when the outline does not project as a polygon (a point not
        finite, or on the other side of the camera's focal plane from the rest, or beyond
        2²⁶ pixels).
    """
    r0, r1, c0, c1 = (int(v) for v in roi)
    hom = np.c_[outline, np.ones(len(outline))] @ np.asarray(p, float).T
    w = hom[:, 2]
    if not (np.isfinite(hom).all() and (np.all(w > 0) or np.all(w < 0))):
        return None
    uv = hom[:, :2] / w[:, None] - [c0, r0]
    if np.abs(uv).max() >= 2**26:
        return None
    mask = np.zeros((max(r1 - r0, 0), max(c1 - c0, 0)), np.uint8)
    if mask.size:
        cv2.fillPoly(mask, [np.rint(uv * 16).astype(np.int32)], 1, shift=4)
    return mask


def _profile_table(planform: Planform, n: int = 512) -> np.ndarray:
    """:meth:`Planform.profile` on ``n + 1`` even span fractions (a lookup table)."""
    return planform.profile(np.linspace(0.0, 1.0, n + 1))


def _disk(k: int) -> np.ndarray:
    """``k`` points spread evenly over the unit disk (sunflower), shape (k, 2)."""
    r = np.sqrt((np.arange(k) + 0.5) / k)
    a = np.arange(k) * np.pi * (3 - np.sqrt(5))
    return np.column_stack([r * np.cos(a), r * np.sin(a)])


def _jacobian(p: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    h = p @ np.append(x, 1.0)
    uv = h[:2] / h[2]
    j = (p[:2, :3] - np.outer(uv, p[2, :3])) / h[2]
    return uv, j


def _uv(p: np.ndarray, x: np.ndarray) -> np.ndarray:
    h = p @ np.append(x, 1.0)
    return h[:2] / h[2]


def _segment_distance(pts: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of 2D points ``(n, 2)`` to the segment ``a``–``b``."""
    d = b - a
    t = np.clip((pts - a) @ d / max(float(d @ d), 1e-12), 0.0, 1.0)
    return np.linalg.norm(pts - a - t[:, None] * d, axis=1)


def _compiled(**options):
    """``numba.njit``, its machine code cached beside the package (or in the user's cache
    folder); where neither can be written, compiled afresh in each process."""
    def wrap(fn):
        try:
            return numba.njit(cache=True, **options)(fn)
        except RuntimeError:  # numba: "cannot cache function ...: no locator available"
            return numba.njit(**options)(fn)
    return wrap


@_compiled(nogil=True)
def _add_view(total, weights, value, m, corner, disk, ax1, ax2, off, pts, table, ahead,
              behind):  # pragma: no cover (compiled)
    """Add one view's weighted F1 of ``k`` candidate poses to ``total`` and its weight to
    ``weights`` (both (k,), in place).

    ``value`` (h, w): 1 wing, 0 outside the fly, -1 body or unknown, its pixel (0, 0) at
    ``corner`` in the image; ``m`` (2,): the linearisation point in the image; ``disk`` (n, 2):
    the sample points in planform coordinates; ``ax1, ax2`` (k, 2): the image of each
    candidate's half span and half chord; ``off`` (k, 2): its centre's offset from ``m``, to
    which ``pts`` (p, 2), the wing's pixels, are relative; ``table``: the planform's profile at
    even span fractions; ``ahead, behind``: the chord's extent either side of the span axis.

    Precision: of a candidate's sample points clear of the body (and inside the image), the
    share on the fly; recall: the share of ``pts`` inside it (views with fewer than 5 count
    through precision only); the weight: the share of sample points clear of the body. The
    arithmetic is numpy's element by element and in the same order, so that the scores are
    those of the array expressions to the bit.
    """
    k, n, p = ax1.shape[0], disk.shape[0], pts.shape[0]
    h, w = value.shape
    last = table.shape[0] - 1
    half_last = 0.5 * last
    for i in range(k):
        bx = m[0] + off[i, 0] - corner[0]
        by = m[1] + off[i, 1] - corner[1]
        clear = 0
        hits = 0
        for t in range(n):
            qx = bx + disk[t, 0] * ax1[i, 0] + disk[t, 1] * ax2[i, 0]
            qy = by + disk[t, 0] * ax1[i, 1] + disk[t, 1] * ax2[i, 1]
            v = value[_pixel(qy, h), _pixel(qx, w)]
            if v >= 0:
                clear += 1
                if v > 0:
                    hits += 1
        prec = hits / max(clear, 1)
        weight = clear / n
        if p >= 5:
            det = ax1[i, 0] * ax2[i, 1] - ax1[i, 1] * ax2[i, 0]
            if abs(det) < 1e-9:
                det = 1e-9
            inside = 0
            for t in range(p):
                px = pts[t, 0] - off[i, 0]
                py = pts[t, 1] - off[i, 1]
                x = (ax2[i, 1] * px - ax2[i, 0] * py) / det
                y = (ax1[i, 0] * py - ax1[i, 1] * px) / det
                y = y / (ahead if y > 0 else behind)
                r = np.rint((x + 1) * half_last)
                g = table[int(r)] if 0 <= r <= last else 0.0
                if abs(y) <= g:
                    inside += 1
            rec = inside / p
            total[i] += weight * 2 * prec * rec / max(prec + rec, 1e-9)
        else:
            total[i] += weight * prec
        weights[i] = weights[i] + weight


@_compiled(inline="always")
def _pixel(q, size):  # pragma: no cover (compiled)
    """numpy's ``clip(rint(q).astype(int), 0, size - 1)``, a value that does not fit an int
    included (it becomes the smallest int, so 0)."""
    r = np.rint(q)
    if not r < 2.0**63 or r < 0:
        return 0
    return min(int(r), size - 1)


def _scorer(projections, full, dark, root, tip, *, planform, other, samples, max_pixels,
            pad_mm=0.0, other_outline=None):
    """How well wing poses fit the silhouettes, as a function ``score(spans, chords)``.

    A pose is a span direction from ``root`` (the length is ``|tip - root|``) and a chord
    orthogonal to it: ``score`` maps arrays of shape (k, 3) of each to scores of shape (k,).
    The cameras are linearised at the wing's centre and its pixels gathered once, for poses
    whose tip lies within ``pad_mm`` of ``tip``. Pixels nearer ``other``'s span (by half a
    chord) or inside ``other_outline``'s projection are the other wing's. Returns
    ``(score, s, u1, u2)`` (``s`` the span of ``tip``, ``u1, u2`` a basis normal to it), or
    None if there is nothing to fit.
    """
    span = tip - root
    length = np.linalg.norm(span)
    if not np.isfinite(length) or length <= 0:
        return None
    s = span / length
    u1 = cross(s, [1.0, 0, 0] if abs(s[0]) < 0.9 else [0, 1.0, 0])
    u1 /= np.linalg.norm(u1)
    u2 = cross(s, u1)
    centre = 0.5 * (root + tip)
    a, b = 0.5 * length, 0.5 * planform.chord_ratio * length
    views = []
    for p, f, d in zip(projections, full, dark, strict=True):
        m, j = _jacobian(p, centre)
        reach = (a + pad_mm) * np.linalg.norm(j, 2) * 1.05 + 1
        h, w = f.shape
        r0, r1 = int(max(0, m[1] - reach)), int(min(h, m[1] + reach + 1))
        c0, c1 = int(max(0, m[0] - reach)), int(min(w, m[0] + reach + 1))
        if r0 >= r1 or c0 >= c1:
            continue
        fly, body = f[r0:r1, c0:c1] > 0, d[r0:r1, c0:c1] > 0
        ys, xs = np.nonzero(fly & ~body)
        pts = np.column_stack([xs + c0, ys + r0]).astype(float)
        if other is not None and np.isfinite(other[0]).all() and np.isfinite(other[1]).all():
            mine = _segment_distance(pts, _uv(p, root), _uv(p, tip))
            theirs = _segment_distance(pts, _uv(p, other[0]), _uv(p, other[1]))
            # where the wings overlap in this view the pixels belong to both: only pixels
            # clearly nearer the other wing (by half a chord) are left out
            pts = pts[mine <= theirs + b * np.linalg.norm(j, 2)]
        foot = None if other_outline is None else outline_mask(p, other_outline,
                                                               (r0, r1, c0, c1))
        if foot is not None and len(pts):
            # the other wing's model, posed: the pixels it covers are explained, so no pose of
            # this wing gains recall by covering them; its recall is of the pixels left
            ij = pts.astype(int) - [c0, r0]
            pts = pts[foot[ij[:, 1], ij[:, 0]] == 0]
        pts = pts - m
        pts = pts[np.sum(pts**2, 1) <= reach**2]
        if len(pts) > max_pixels:  # recall is a share: an even subsample measures it as well
            pts = pts[:: int(np.ceil(len(pts) / max_pixels))]
        # 1 wing, 0 outside the fly, -1 body (the wing may be there or not), on the window
        # with a border of zeros (outside it: outside the fly, for any candidate), except
        # where the window meets the image's border: beyond it nothing is known (-1)
        value = np.zeros((r1 - r0 + 2, c1 - c0 + 2))
        value[1:-1, 1:-1] = np.where(body, -1.0, 1.0 * fly)
        for edge, at in ((r0 == 0, np.s_[0, :]), (r1 == h, np.s_[-1, :]),
                         (c0 == 0, np.s_[:, 0]), (c1 == w, np.s_[:, -1])):
            if edge:
                value[at] = -1.0
        views.append((value, np.array([c0 - 1.0, r0 - 1.0]), m, j, pts))
    if not views:
        return None
    # planform coordinates: along the span in [-1, 1] (x a), across it ahead of the axis up
    # to 2 f g (x b = half the maximum chord; g the profile) and behind it down to -2 (1 - f) g;
    # the sample points: the unit disk, squeezed across to the profile
    table = _profile_table(planform)
    last = len(table) - 1

    def profile(x):  # g at span coordinates x in [-1, 1] (0 outside; as in _add_view)
        i = np.rint((x + 1) * (0.5 * last)).astype(int)
        return np.where((i >= 0) & (i <= last), table[np.clip(i, 0, last)], 0.0)

    lead = planform.leading_edge_fraction
    ahead, behind = 2 * lead, 2 * (1 - lead)
    disk = _disk(samples)
    round_ = np.sqrt(np.clip(1 - disk[:, 0] ** 2, 1e-6, None))
    across = disk[:, 1] * profile(disk[:, 0]) / round_
    disk = np.column_stack([disk[:, 0], np.where(across > 0, ahead, behind) * across])

    def score(spans: np.ndarray, chords: np.ndarray) -> np.ndarray:
        total = np.zeros(len(chords))
        weights = np.zeros(len(chords))
        moved = a * (spans - s)                     # (k, 3) centre offsets
        for value, corner, m, j, pts in views:
            _add_view(total, weights, value, m, corner, disk, (a * spans) @ j.T,
                      (b * chords) @ j.T, moved @ j.T, pts, table, ahead, behind)
        return total / np.maximum(weights, 1e-9)

    return score, s, u1, u2


def _turn(span: np.ndarray, chord: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """``chord`` turned about ``span`` by angles ``psi`` (radians, shape (k,)): shape (k, 3)."""
    psi = np.asarray(psi, dtype=float)[:, None]
    return np.cos(psi) * chord + np.sin(psi) * cross(span, chord)


def _best_turn(score, span: np.ndarray, chord: np.ndarray, half_deg: float,
               step_deg: float) -> tuple[np.ndarray, float]:
    """Best chord within ``half_deg`` of ``chord`` about ``span``, and its score."""
    psi = np.deg2rad(np.arange(-half_deg, half_deg + 1e-9, step_deg))
    chords = _turn(span, chord, psi)
    vals = score(np.broadcast_to(span, chords.shape), chords)
    k = int(np.argmax(vals))
    best = psi[k]
    if 0 < k < len(psi) - 1:  # parabolic peak between the samples
        y0, y1, y2 = vals[k - 1], vals[k], vals[k + 1]
        den = y0 - 2 * y1 + y2
        if den < 0:
            best += np.clip(0.5 * (y0 - y2) / den, -1, 1) * np.deg2rad(step_deg)
    return _turn(span, chord, [best])[0], float(vals[k])


def _candidates(found, n: int, coarse_deg: float, fine_deg: float,
                min_separation_deg: float) -> list[tuple[np.ndarray, float]]:
    """Distinct local maxima of the fit over a full turn about the scorer's span."""
    score, s, u1, _ = found
    psi = np.deg2rad(np.arange(0.0, 360.0, coarse_deg))
    chords = _turn(s, u1, psi)
    sc = score(np.broadcast_to(s, chords.shape), chords)
    half = len(psi) // 2
    folded = np.maximum(sc[:half], sc[half:2 * half])  # the chord as an axis (mod 180°)
    peaks = [i for i in range(half)
             if folded[i] >= folded[i - 1] and folded[i] >= folded[(i + 1) % half]]
    peaks.sort(key=lambda i: -folded[i])
    chosen = []
    for i in peaks:
        if all(min(abs(i - j), half - abs(i - j)) * coarse_deg >= min_separation_deg
               for j in chosen):
            chosen.append(i)
        if len(chosen) == n:
            break
    out = [_best_turn(score, s, chords[i] if sc[i] >= sc[i + half] else chords[i + half],
                      coarse_deg, fine_deg) for i in chosen]
    return _distinct(out, n, min_separation_deg)


def _distinct(cands: list, n: int, min_separation_deg: float) -> list[tuple[np.ndarray, float]]:
    """The best ``n`` of ``(chord, score)`` candidates, best first, each at least
    ``min_separation_deg`` from every better one as an axis (a chord and its reverse are
    one wing plane, which the tracking reads as one wing pitch): two peaks refined each
    within its own range can end on the same one."""
    out = []
    for c, sc in sorted(cands, key=lambda cs: -cs[1]):
        if all(np.degrees(np.arccos(min(1.0, abs(float(np.dot(c, k)))))) >= min_separation_deg
               for k, _ in out):
            out.append((c, sc))
        if len(out) == n:
            break
    return out


def _move_span(score, root: np.ndarray, tip: np.ndarray, span: np.ndarray, chord: np.ndarray,
               best: float, steps_mm: Sequence[float], max_shift_mm: float, turn_deg: float):
    """Pattern search of the span (tip across it) and chord; see :func:`fit_wing`."""
    length = np.linalg.norm(tip - root)
    turn = np.deg2rad(turn_deg)
    grid = np.array([(i, k) for i in (-1, 0, 1) for k in (-1, 0, 1) if i or k], float)
    c = chord
    for step in steps_mm:
        for _ in range(8):
            normal = cross(span, c)
            moved = length * span + step * (grid[:, :1] * c + grid[:, 1:] * normal)
            moved = moved[np.linalg.norm(root + moved - tip, axis=1) <= max_shift_mm]
            spans = moved / np.linalg.norm(moved, axis=1, keepdims=True)
            chords = c - np.sum(c * spans, 1, keepdims=True) * spans
            chords /= np.linalg.norm(chords, axis=1, keepdims=True)
            spans = np.vstack([spans, span, span])
            chords = np.vstack([chords, _turn(span, c, [turn, -turn])])
            vals = score(spans, chords)
            k = int(np.argmax(vals))
            if vals[k] <= best:
                break
            span, c, best = spans[k], chords[k], float(vals[k])
    return span, c, best


def fit_chord(projections, full, dark, root, tip, **kw) -> tuple[np.ndarray, float]:
    """The best chord of :func:`fit_chords` and its score (NaN chord and 0 if none)."""
    found = fit_chords(projections, full, dark, root, tip, n=1, **kw)
    return found[0] if found else (np.full(3, np.nan), 0.0)


def fit_chords(projections: np.ndarray, full: Sequence[np.ndarray], dark: Sequence[np.ndarray],
               root: np.ndarray, tip: np.ndarray, **kw) -> list[tuple[np.ndarray, float]]:
    """Chord directions of a wing about a given span that fit the silhouettes.

    :func:`fit_wing` with the span kept (``max_shift_mm=0``); the same parameters otherwise.

    Returns
    -------
    list of (chord, score)
        As :func:`fit_wing`.
    """
    return fit_wing(projections, full, dark, root, tip, max_shift_mm=0.0, **kw)[1]


def fit_wing(projections: np.ndarray, full: Sequence[np.ndarray], dark: Sequence[np.ndarray],
             root: np.ndarray, tip: np.ndarray, *, planform: Planform = Planform(),
             other=None, other_outline: np.ndarray | None = None, n: int = 2,
             coarse_deg: float = 10.0, fine_deg: float = 2.0,
             min_separation_deg: float = 20.0, samples: int = 128, max_pixels: int = 800,
             max_shift_mm: float = 0.2,
             steps_mm: Sequence[float] = (0.08, 0.04, 0.02),
             turn_deg: float = 4.0) -> tuple[np.ndarray, list[tuple[np.ndarray, float]]]:
    """A wing's span and its rotations about it that fit the silhouettes.

    The chord is swept through a full turn about the span ``root``–``tip``; some views leave
    two rotations nearly equally good (mirror images of each other for the cameras), so the
    runners-up are kept for the tracking to choose by continuity. Then the span itself: the
    tip of a voxel hull is coarse (voxels, and a hull puffed where no camera sees the wing
    edge-on), the silhouettes place it better. A pattern search moves the tip along the best
    chord and along the wing's normal (a 3 × 3 grid ``step`` apart; the root and the span's
    length fixed) and turns the chord by ``turn_deg`` either way, to the best of these until
    the current pose is best, then with the next, smaller step of ``steps_mm``; runners-up
    scoring within 5 % of the best are searched from too, and the search ending best sets the
    span. The chord and the runners-up are then refined about it.

    Parameters
    ----------
    projections : numpy.ndarray, shape (n_cams, 3, 4)
    full, dark : sequences of numpy.ndarray, shape (H, W)
        Fly and body silhouettes (nonzero inside), one per camera.
    root, tip : numpy.ndarray, shape (3,)
        Ends of the wing along its span (mm, lab frame): hinge and a first tip (the hull's).
    planform : Planform
        The model wing's shape (its share ahead of the span axis makes the fit tell leading
        from trailing edge).
    other : (root, tip) of the other wing, optional
        Silhouette pixels nearer (by more than half a chord) to the other wing's span, in the
        image, are not this wing's.
    other_outline : numpy.ndarray, shape (m, 3), optional
        The other wing's model, posed (a closed outline, mm, lab frame; e.g.
        :func:`posed_outline`): silhouette pixels inside its projection are explained by it
        and left out of this wing's recall (see
        :meth:`hullrec.reconstruct.FrameReconstructor.fit_wings`).
    n : int
        Candidates returned at most (distinct local maxima, ``min_separation_deg`` apart).
    coarse_deg, fine_deg : float
        Steps of the sweep over a full turn and of its refinement.
    samples : int
        Points spread over each candidate for its precision.
    max_pixels : int
        Wing pixels per camera used for the recall (an even subsample beyond this).
    max_shift_mm : float
        The tip moves at most this far from ``tip`` (0: the span is kept).
    steps_mm : sequence of float
        Step lengths of the span search, coarse to fine.
    turn_deg : float
        Turn of the chord per search step, and the range of the final refinement.

    Returns
    -------
    tip : numpy.ndarray, shape (3,)
        The wing's tip, at the distance of ``tip`` from ``root``.
    list of (chord, score)
        Best first. ``chord``: unit vector (trailing to leading edge), orthogonal to the
        returned span; ``score``: mean F1 over cameras, each weighted by the share of the
        candidate it sees clear of the body (0..1). Empty if nothing to fit.
    """
    found = _scorer(projections, full, dark, root, tip, planform=planform, other=other,
                    samples=samples, max_pixels=max_pixels,
                    pad_mm=max_shift_mm, other_outline=other_outline)
    if found is None:
        return tip, []
    # spare peaks for the runners-up: refined, two of them can end on one
    cands = _candidates(found, n + 2 if n > 1 else n, coarse_deg, fine_deg,
                        min_separation_deg)
    if not cands or max_shift_mm <= 0 or not len(steps_mm):
        return tip, cands[:n]
    score, s0 = found[0], found[1]
    # from the best rotation, and from any runner-up nearly as good (the tip of a hull can
    # favour the mirror rotation): the search that ends best sets the span
    searched = [(i, _move_span(score, root, tip, s0, c, sc, steps_mm, max_shift_mm, turn_deg))
                for i, (c, sc) in enumerate(cands[:n]) if sc >= 0.95 * cands[0][1]]
    won, (span, chord, _) = max(searched, key=lambda r: r[1][2])
    out = []
    for c, _ in cands:  # every rotation, refined about that span
        c = c - np.dot(c, span) * span
        out.append(_best_turn(score, span, c / np.linalg.norm(c), turn_deg, fine_deg))
    out[won] = max(out[won], _best_turn(score, span, chord, turn_deg, fine_deg),
                   key=lambda cs: cs[1])
    return root + np.linalg.norm(tip - root) * span, _distinct(out, n, min_separation_deg)
