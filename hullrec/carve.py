"""Voxel hulls: space carving from silhouettes, coarse to fine.

A voxel is occupied when its centre projects inside the silhouette in every camera whose image
holds it. The cube around the fly is carved hierarchically: at each coarse level a voxel is
kept when, in every camera, the silhouette comes within the projected radius of the voxel (a
distance transform of the silhouette gives that in one look-up), so no voxel that could hold
an occupied child is lost (the radius reaches the farthest final voxel centre below it); kept
voxels are split in eight, down to the final voxel size, where centres are tested exactly.
The result equals an exhaustive carve of the same grid. Cameras are DLT projections (OpenCV
pixels) of points in the lab frame; nothing assumes orthogonal views or a particular image
size.

A voxel whose centre projects outside a camera's image is not carved by that camera: outside
the image is unknown, not empty (a fly cut by the image border is not cut in 3D), as the
silhouettes' unknown pixels are (:meth:`hullrec.segment.Silhouettes.carving`). A camera
whose image the cube misses entirely constrains nothing. But a voxel needs at least two
cameras whose images hold it (``min_views``): one view alone does not place anything along
its rays.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from calibration import dlt_to_matrix

__all__ = ["Hull", "carve", "carve_naive", "pixels_per_mm", "projection_matrices"]


@dataclass(frozen=True, eq=False)
class Hull:
    """Occupied voxels of one frame.

    Attributes
    ----------
    points : numpy.ndarray, shape (N, 3)
        Voxel centres, lab frame (mm).
    index : numpy.ndarray, shape (N, 3), int32
        Voxel indices on the fine grid: ``points = origin + index * voxel_mm``.
    origin : numpy.ndarray, shape (3,)
    voxel_mm : float
    shape : (int, int, int)
        Fine-grid size.
    dark, body : numpy.ndarray, shape (N,), bool
        Whether the voxel is also inside every dark (body and pin) and every body silhouette.
    """

    points: np.ndarray
    index: np.ndarray
    origin: np.ndarray
    voxel_mm: float
    shape: tuple[int, int, int]
    dark: np.ndarray
    body: np.ndarray

    def __len__(self) -> int:
        return len(self.points)


def projection_matrices(dlts: np.ndarray) -> np.ndarray:
    """Stack DLT coefficient rows ``(n_cams, 11)`` into ``(n_cams, 3, 4)`` matrices."""
    return np.stack([dlt_to_matrix(d) for d in np.atleast_2d(dlts)])


def _project(p_stack: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rounded pixel columns and rows ``(n_cams, N)`` of points ``(N, 3)``."""
    h = x @ p_stack[:, :3].T + p_stack[:, 3]
    h = h.reshape(len(x), -1, 3)
    w = h[..., 2]
    u = np.rint(h[..., 0] / w).astype(np.int32).T
    v = np.rint(h[..., 1] / w).astype(np.int32).T
    return u, v


def pixels_per_mm(p: np.ndarray, centre: np.ndarray) -> float:
    """Largest image displacement (px) per mm of motion near ``centre`` for one camera: the
    largest singular value of the projection's Jacobian there (``p``: shape (3, 4), lab mm to
    pixels; ``centre``: shape (3,), mm)."""
    h = p @ np.append(np.asarray(centre, float), 1.0)
    jac = (p[:2, :3] - np.outer(h[:2] / h[2], p[2, :3])) / h[2]
    return float(np.linalg.norm(jac, 2))


def _lookup(img: np.ndarray, u: np.ndarray, v: np.ndarray, off=(0, 0), fill=0):
    h, w = img.shape
    cu, cv_ = u - off[1], v - off[0]
    ok = (cu >= 0) & (cu < w) & (cv_ >= 0) & (cv_ < h)
    out = np.full(u.shape, fill, dtype=img.dtype)
    out[ok] = img[cv_[ok], cu[ok]]
    return out


_CHILDREN = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], np.int32)


def carve(projections: np.ndarray, full: Sequence[np.ndarray], *, centre, half_size_mm: float,
          voxel_mm: float = 0.05, levels: int = 5, dark: Sequence[np.ndarray] | None = None,
          body: Sequence[np.ndarray] | None = None, min_views: int = 2) -> Hull:
    """Carve the hull of one frame set.

    Parameters
    ----------
    projections : numpy.ndarray, shape (n_cams, 3, 4)
        Camera matrices mapping lab-frame mm to OpenCV pixels.
    full : sequence of numpy.ndarray, shape (H, W)
        Silhouettes (nonzero = fly), one per camera; beyond its border an image is unknown
        (counts as fly).
    centre : array_like, shape (3,)
        Centre of the cube (mm, lab frame).
    half_size_mm : float
        Half the cube's side; the cube is rounded up to whole top-level voxels.
    voxel_mm : float
        Final voxel size.
    levels : int
        Levels of the hierarchy (the top voxel is ``voxel_mm * 2**(levels-1)``).
    dark, body : sequences of masks, optional
        Further silhouettes tested on the final voxels only (see :class:`Hull`).
    min_views : int
        A voxel is kept only where at least this many cameras' images hold it (at most the
        number of cameras).

    Returns
    -------
    Hull
    """
    p = np.asarray(projections, dtype=float)
    n_cams = len(p)
    centre = np.asarray(centre, dtype=float)
    top = voxel_mm * 2 ** (levels - 1)
    n_top = max(1, int(np.ceil(2 * half_size_mm / top - 1e-9)))
    n_fine = n_top * 2 ** (levels - 1)
    origin = centre - (n_fine - 1) / 2 * voxel_mm  # centre of fine voxel (0, 0, 0)
    p_stack = p.reshape(-1, 4)

    # distance from each pixel to the silhouette, in the window the cube projects to; pixels
    # beyond the image border count as silhouette (unknown: no evidence that a voxel is empty)
    corners = centre + (n_fine / 2 * voxel_mm) * (2 * _CHILDREN - 1)
    cu, cv_ = _project(p_stack, corners)
    dist, offs, seen, edged = [], [], [], []
    sizes = np.array([m.shape for m in full], float)  # (H, W) per camera
    scales = np.array([pixels_per_mm(p[c], centre) for c in range(n_cams)])
    min_views = min(min_views, n_cams)
    for c in range(n_cams):
        h, w = full[c].shape
        c0, c1 = cu[c].min() - 2, cu[c].max() + 3
        r0, r1 = cv_[c].min() - 2, cv_[c].max() + 3
        if max(0, c0) >= min(w, c1) or max(0, r0) >= min(h, r1):
            continue  # the cube is outside this camera's image: it constrains nothing
        if c0 < 0 or r0 < 0 or c1 > w or r1 > h:
            edged.append(c)  # the image holds only part of the cube
        crop = np.ones((r1 - r0, c1 - c0), np.uint8)
        crop[max(0, r0) - r0:min(h, r1) - r0, max(0, c0) - c0:min(w, c1) - c0] = \
            full[c][max(0, r0):min(h, r1), max(0, c0):min(w, c1)] > 0
        dist.append(cv2.distanceTransform((crop == 0).astype(np.uint8), cv2.DIST_L2, 5))
        offs.append((r0, c0))
        seen.append(c)
    if len(seen) < min_views:
        return _empty(origin, voxel_mm, n_fine)
    # the cameras whose image holds all of the cube hold every voxel: only the others count
    counted = edged if len(seen) - len(edged) < min_views else []
    base = len(seen) - len(counted)

    idx = np.stack(np.meshgrid(*[np.arange(n_top)] * 3, indexing="ij"), -1).reshape(-1, 3)
    idx = idx.astype(np.int32)
    for level in range(levels - 1, 0, -1):
        size = voxel_mm * 2**level
        x = origin + (idx * 2**level + (2**level - 1) / 2) * voxel_mm
        u, v = _project(p_stack, x)
        # farthest final centre below this voxel, in pixels, plus rounding of both projected
        # centres (0.5 + 0.71 px) and the distance transform's approximation
        radius = 1.05 * scales * (size - voxel_mm) * np.sqrt(3) / 2 + 1.3
        keep = np.ones(len(idx), bool)
        for k, c in enumerate(seen):
            d = _lookup(dist[k], u[c], v[c], offs[k], fill=0.0)
            keep &= d <= radius[c]
        if counted:
            # whether a final centre below it may fall inside the image (distance of the
            # projected centre to the image's rectangle within the radius)
            views = np.full(len(idx), base)
            for c in counted:
                du = np.maximum(0, np.maximum(-0.5 - u[c], u[c] - (sizes[c, 1] - 0.5)))
                dv = np.maximum(0, np.maximum(-0.5 - v[c], v[c] - (sizes[c, 0] - 0.5)))
                views += np.hypot(du, dv) <= radius[c]
            keep &= views >= min_views
        idx = (idx[keep, None, :] * 2 + _CHILDREN[None]).reshape(-1, 3)
        if not len(idx):
            return _empty(origin, voxel_mm, n_fine)
    x = origin + idx * voxel_mm
    u, v = _project(p_stack, x)
    keep = base + _held(u[counted], v[counted], sizes[counted]) >= min_views
    for c in range(n_cams):
        keep &= _lookup(full[c], u[c], v[c], fill=1) > 0
    idx, x, u, v = idx[keep], x[keep], u[:, keep], v[:, keep]
    flags = []
    for masks in (dark, body):
        f = np.ones(len(idx), bool)
        if masks is not None:
            for c in range(n_cams):
                f &= _lookup(masks[c], u[c], v[c], fill=1) > 0
        flags.append(f)
    return Hull(points=x, index=idx, origin=origin, voxel_mm=voxel_mm,
                shape=(n_fine,) * 3, dark=flags[0], body=flags[0] & flags[1])


def _held(u: np.ndarray, v: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """How many cameras' images hold each rounded projection ``(n_cams, N)``; ``sizes`` is
    ``(n_cams, 2)``, (H, W) per camera."""
    h, w = sizes[:, :1], sizes[:, 1:]
    return np.sum((u >= 0) & (u < w) & (v >= 0) & (v < h), axis=0)


def _empty(origin, voxel_mm, n):
    z = np.zeros(0, bool)
    return Hull(np.zeros((0, 3)), np.zeros((0, 3), np.int32), origin, voxel_mm, (n,) * 3, z, z)


def carve_naive(projections: np.ndarray, full: Sequence[np.ndarray], *, centre,
                half_size_mm: float, voxel_mm: float = 0.05, min_views: int = 2) -> np.ndarray:
    """Reference carve: every voxel of the cube tested against every silhouette (numpy).

    For tests and the speed benchmark; a voxel projecting outside an image is kept by that
    camera, and needs ``min_views`` images that hold it, as in :func:`carve`. Returns the
    occupied voxel centres ``(N, 3)``.
    """
    p_stack = np.asarray(projections, dtype=float).reshape(-1, 4)
    n = max(1, int(np.ceil(2 * half_size_mm / voxel_mm - 1e-9)))
    ax = (np.arange(n) - (n - 1) / 2) * voxel_mm
    x = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1).reshape(-1, 3) + centre
    u, v = _project(p_stack, x)
    sizes = np.array([m.shape for m in full], float)
    keep = _held(u, v, sizes) >= min(min_views, len(full))
    for c in range(len(full)):
        keep &= _lookup(full[c], u[c], v[c], fill=1) > 0
    return x[keep]
