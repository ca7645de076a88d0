"""Voxel hulls: space carving from silhouettes, coarse to fine.

A voxel is occupied when its centre projects inside the silhouette in every camera. The cube
around the fly is carved hierarchically: at each coarse level a voxel is kept when, in every
camera, the silhouette comes within the projected radius of the voxel (a distance transform
of the silhouette gives that in one look-up), so no voxel that could hold an occupied child is
lost (the radius reaches the farthest final voxel centre below it); kept voxels are split in
eight, down to the final voxel size, where centres are tested exactly. The result equals an
exhaustive carve of the same grid. Cameras are DLT projections (OpenCV pixels) of points in
the lab frame; nothing assumes orthogonal views or a particular image size.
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
    """Largest image displacement (px) per mm of motion near ``centre`` for one camera."""
    def uv(x):
        h = p @ np.append(x, 1.0)
        return h[:2] / h[2]
    j = np.column_stack([(uv(centre + 1e-3 * e) - uv(centre - 1e-3 * e)) / 2e-3
                         for e in np.eye(3)])
    return float(np.linalg.norm(j, 2))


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
          body: Sequence[np.ndarray] | None = None) -> Hull:
    """Carve the hull of one frame set.

    Parameters
    ----------
    projections : numpy.ndarray, shape (n_cams, 3, 4)
        Camera matrices mapping lab-frame mm to OpenCV pixels.
    full : sequence of numpy.ndarray, shape (H, W)
        Silhouettes (nonzero = fly), one per camera.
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

    # distance from each pixel to the silhouette, in the window the cube projects to
    corners = centre + (n_fine / 2 * voxel_mm) * (2 * _CHILDREN - 1)
    cu, cv_ = _project(p_stack, corners)
    dist, offs, scales = [], [], []
    for c in range(n_cams):
        h, w = full[c].shape
        c0, c1 = max(0, cu[c].min() - 2), min(w, cu[c].max() + 3)
        r0, r1 = max(0, cv_[c].min() - 2), min(h, cv_[c].max() + 3)
        if c0 >= c1 or r0 >= r1:
            return _empty(origin, voxel_mm, n_fine)
        crop = full[c][r0:r1, c0:c1]
        dist.append(cv2.distanceTransform((crop == 0).astype(np.uint8), cv2.DIST_L2, 5))
        offs.append((r0, c0))
        scales.append(pixels_per_mm(p[c], centre))
    scales = np.array(scales)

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
        for c in range(n_cams):
            d = _lookup(dist[c], u[c], v[c], offs[c], fill=np.inf)
            keep &= d <= radius[c]
        idx = (idx[keep, None, :] * 2 + _CHILDREN[None]).reshape(-1, 3)
        if not len(idx):
            return _empty(origin, voxel_mm, n_fine)
    x = origin + idx * voxel_mm
    u, v = _project(p_stack, x)
    keep = np.ones(len(idx), bool)
    for c in range(n_cams):
        keep &= _lookup(full[c], u[c], v[c]) > 0
    idx, x, u, v = idx[keep], x[keep], u[:, keep], v[:, keep]
    flags = []
    for masks in (dark, body):
        f = np.ones(len(idx), bool)
        if masks is not None:
            for c in range(n_cams):
                f &= _lookup(masks[c], u[c], v[c]) > 0
        flags.append(f)
    return Hull(points=x, index=idx, origin=origin, voxel_mm=voxel_mm,
                shape=(n_fine,) * 3, dark=flags[0], body=flags[0] & flags[1])


def _empty(origin, voxel_mm, n):
    z = np.zeros(0, bool)
    return Hull(np.zeros((0, 3)), np.zeros((0, 3), np.int32), origin, voxel_mm, (n,) * 3, z, z)


def carve_naive(projections: np.ndarray, full: Sequence[np.ndarray], *, centre,
                half_size_mm: float, voxel_mm: float = 0.05) -> np.ndarray:
    """Reference carve: every voxel of the cube tested against every silhouette (numpy).

    For tests and the speed benchmark. Returns the occupied voxel centres ``(N, 3)``.
    """
    p_stack = np.asarray(projections, dtype=float).reshape(-1, 4)
    n = max(1, int(np.ceil(2 * half_size_mm / voxel_mm - 1e-9)))
    ax = (np.arange(n) - (n - 1) / 2) * voxel_mm
    x = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1).reshape(-1, 3) + centre
    u, v = _project(p_stack, x)
    keep = np.ones(len(x), bool)
    for c in range(len(full)):
        keep &= _lookup(full[c], u[c], v[c]) > 0
    return x[keep]
