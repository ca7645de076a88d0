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

__all__ = ["fit_chord"]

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


def fit_chord(projections: np.ndarray, full: Sequence[np.ndarray], dark: Sequence[np.ndarray],
              root: np.ndarray, tip: np.ndarray, *, chord_ratio: float = 0.28,
              leading_edge_fraction: float = 0.4, coarse_deg: float = 6.0,
              fine_deg: float = 1.0) -> tuple[np.ndarray, float]:
    """Chord direction of a wing from the silhouettes.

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

    Returns
    -------
    chord : numpy.ndarray, shape (3,)
        Unit chord (trailing to leading edge), orthogonal to ``tip - root``; NaN if not
        fitted.
    score : float
        Mean F1 over cameras of the best candidate (0..1).
    """
    span = tip - root
    length = np.linalg.norm(span)
    if not np.isfinite(length) or length <= 0:
        return np.full(3, np.nan), 0.0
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
        pts = np.column_stack([xs + c0, ys + r0]).astype(float) - m
        pts = pts[np.sum(pts**2, 1) <= reach**2]
        views.append((f, m, j, pts))
    if not views:
        return np.full(3, np.nan), 0.0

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
    best = psi[np.argmax(sc)]
    fine = best + np.deg2rad(np.arange(-coarse_deg, coarse_deg + 1e-9, fine_deg))
    sf = score(fine)
    k = int(np.argmax(sf))
    # parabolic peak between the fine samples
    if 0 < k < len(fine) - 1:
        y0, y1, y2 = sf[k - 1], sf[k], sf[k + 1]
        den = y0 - 2 * y1 + y2
        step = 0.5 * (y0 - y2) / den if den < 0 else 0.0
        best = fine[k] + np.clip(step, -1, 1) * np.deg2rad(fine_deg)
    else:
        best = fine[k]
    c = np.cos(best) * u1 + np.sin(best) * u2
    return c, float(sf[k])
