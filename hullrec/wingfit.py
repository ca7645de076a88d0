"""Wing rotation about its span, fitted to the 2D silhouettes.

A voxel hull of a thin wing is puffed up in thickness (most where no camera sees the wing
edge-on), so its shape says little about the wing's rotation about the span. The silhouettes
say much more: a wing nearly edge-on to a camera is a thin line there, face-on a wide ellipse.
Here the wing is a flat ellipse from root to tip (width ``chord_ratio`` × length, as
a Drosophila wing) that turns about its span; each candidate rotation is projected into every
camera (locally affine: an ellipse) and scored by how well it matches the silhouette:

- *precision*: the share of points spread over the candidate that fall inside the fly's
  silhouette;
- *recall*: the share of the wing's own silhouette pixels (fly but not body, near the wing)
  that the candidate covers.

The score is the sum over cameras of their F1 (views where the wing's pixels are hidden by
the body count through precision only). A coarse sweep over 360° (the planform sits behind its span
axis, so leading and trailing edge differ) is refined around its best.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["fit_chord", "fit_chords"]

# points spread evenly over the unit disk (sunflower), for precision
_K = 64
_R = np.sqrt((np.arange(_K) + 0.5) / _K)
_A = np.arange(_K) * np.pi * (3 - np.sqrt(5))
_DISK = np.column_stack([_R * np.cos(_A), _R * np.sin(_A)])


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


def fit_chord(projections, full, dark, root, tip, **kw) -> tuple[np.ndarray, float]:
    """The best chord of :func:`fit_chords` and its score (NaN chord and 0 if none)."""
    found = fit_chords(projections, full, dark, root, tip, n=1, **kw)
    return found[0] if found else (np.full(3, np.nan), 0.0)


def fit_chords(projections: np.ndarray, full: Sequence[np.ndarray], dark: Sequence[np.ndarray],
               root: np.ndarray, tip: np.ndarray, *, chord_ratio: float = 0.28,
               leading_edge_fraction: float = 0.4, coarse_deg: float = 10.0,
               fine_deg: float = 2.0, other=None, n: int = 2,
               min_separation_deg: float = 20.0,
               max_pixels: int = 400) -> list[tuple[np.ndarray, float]]:
    """Chord directions of a wing that fit the silhouettes: the best, and runners-up.

    Some views leave two rotations about the span nearly equally good (mirror images of each
    other for the cameras); the runner-up lets the tracking choose by continuity.

    Parameters
    ----------
    projections : numpy.ndarray, shape (n_cams, 3, 4)
    full, dark : sequences of numpy.ndarray, shape (H, W)
        Fly and body silhouettes (nonzero inside), one per camera.
    root, tip : numpy.ndarray, shape (3,)
        Ends of the wing along its span (mm, lab frame).
    chord_ratio : float
        Maximum chord over span of the model planform.
    leading_edge_fraction : float
        Share of the chord ahead of the span axis (the planform's centre lies behind the axis
        by ``(0.5 - fraction) × chord``), which makes the fit tell leading from trailing edge.
    other : (root, tip) of the other wing, optional
        Silhouette pixels nearer (by more than half a chord) to the other wing's span, in the
        image, are not this wing's.

    max_pixels : int
        Wing pixels per camera used for the recall (an even subsample beyond this).
    n : int
        Candidates returned at most (distinct local maxima, ``min_separation_deg`` apart).

    Returns
    -------
    list of (chord, score)
        Best first. ``chord``: unit vector (trailing to leading edge), orthogonal to
        ``tip - root``; ``score``: mean F1 over cameras (0..1). Empty if nothing to fit.
    """
    span = tip - root
    length = np.linalg.norm(span)
    if not np.isfinite(length) or length <= 0:
        return []
    s = span / length
    u1 = np.cross(s, [1.0, 0, 0] if abs(s[0]) < 0.9 else [0, 1.0, 0])
    u1 /= np.linalg.norm(u1)
    u2 = np.cross(s, u1)
    centre = 0.5 * (root + tip)
    a, b = 0.5 * length, 0.5 * chord_ratio * length
    views = []
    for p, f, d in zip(projections, full, dark, strict=True):
        m, j = _jacobian(p, centre)
        reach = a * np.linalg.norm(j, 2) * 1.05 + 1
        h, w = f.shape
        r0, r1 = int(max(0, m[1] - reach)), int(min(h, m[1] + reach + 1))
        c0, c1 = int(max(0, m[0] - reach)), int(min(w, m[0] + reach + 1))
        if r0 >= r1 or c0 >= c1:
            continue
        win = (f[r0:r1, c0:c1] > 0) & (d[r0:r1, c0:c1] == 0)
        ys, xs = np.nonzero(win)
        pts = np.column_stack([xs + c0, ys + r0]).astype(float)
        if other is not None and np.isfinite(other[0]).all() and np.isfinite(other[1]).all():
            mine = _segment_distance(pts, _uv(p, root), _uv(p, tip))
            theirs = _segment_distance(pts, _uv(p, other[0]), _uv(p, other[1]))
            # where the wings overlap in this view the pixels belong to both: only pixels
            # clearly nearer the other wing (by half a chord) are left out
            pts = pts[mine <= theirs + b * np.linalg.norm(j, 2)]
        pts = pts - m
        pts = pts[np.sum(pts**2, 1) <= reach**2]
        if len(pts) > max_pixels:  # recall is a share: an even subsample measures it as well
            pts = pts[:: int(np.ceil(len(pts) / max_pixels))]
        views.append((f, m, j, pts))
    if not views:
        return []

    def score(psi: np.ndarray) -> np.ndarray:
        c = np.cos(psi)[:, None] * u1 + np.sin(psi)[:, None] * u2  # (k, 3)
        total = np.zeros(len(psi))
        for f, m0, j, pts0 in views:
            ax1 = j @ (a * s)                       # (2,)
            ax2 = (c * b) @ j.T                     # (k, 2)
            shift = (2 * leading_edge_fraction - 1) * ax2  # planform centre off the axis
            m = m0 + shift[:, None, :]              # (k, 1, 2)
            pts = pts0[None] - shift[:, None, :]     # (k, n, 2)
            # precision: sample points of each candidate ellipse inside the fly
            q = m + _DISK[None, :, :1] * ax1 + _DISK[None, :, 1:] * ax2[:, None, :]
            col = np.rint(q[..., 0]).astype(int)
            row = np.rint(q[..., 1]).astype(int)
            h, w = f.shape
            ok = (col >= 0) & (col < w) & (row >= 0) & (row < h)
            inside = np.zeros(col.shape, bool)
            inside[ok] = f[row[ok], col[ok]] > 0
            prec = inside.mean(1)
            if pts0.shape[0] >= 5:
                # recall: wing pixels inside each candidate ellipse
                det = ax1[0] * ax2[:, 1] - ax1[1] * ax2[:, 0]
                det = np.where(np.abs(det) < 1e-9, 1e-9, det)
                # inverse of [ax1 ax2] applied to pts
                x = ax2[:, 1, None] * pts[..., 0] - ax2[:, 0, None] * pts[..., 1]
                y = -ax1[1] * pts[..., 0] + ax1[0] * pts[..., 1]
                x, y = x / det[:, None], y / det[:, None]
                rec = np.mean(x**2 + y**2 <= 1.0, axis=1)
                total += 2 * prec * rec / np.maximum(prec + rec, 1e-9)
            else:
                total += prec
        return total / len(views)

    psi = np.deg2rad(np.arange(0.0, 360.0, coarse_deg))
    sc = score(psi)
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
    out = []
    for i in chosen:
        start = psi[i] if sc[i] >= sc[i + half] else psi[i + half]
        fine = start + np.deg2rad(np.arange(-coarse_deg, coarse_deg + 1e-9, fine_deg))
        sf = score(fine)
        k = int(np.argmax(sf))
        best = fine[k]
        if 0 < k < len(fine) - 1:  # parabolic peak between the fine samples
            y0, y1, y2 = sf[k - 1], sf[k], sf[k + 1]
            den = y0 - 2 * y1 + y2
            if den < 0:
                best += np.clip(0.5 * (y0 - y2) / den, -1, 1) * np.deg2rad(fine_deg)
        out.append((np.cos(best) * u1 + np.sin(best) * u2, float(sf[k])))
    out.sort(key=lambda cs: -cs[1])
    return out
