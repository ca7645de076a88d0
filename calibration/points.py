"""Calibration from a calibration object: known 3D points seen by each camera."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .dlt import fit_dlt
from .model import Calibration, Camera

__all__ = ["fit_cameras"]


def fit_cameras(
    points: np.ndarray,
    uv: Mapping[str, np.ndarray],
    *,
    image_sizes: Mapping[str, tuple[int, int]] | None = None,
    refine: bool = True,
) -> Calibration:
    """Fit one DLT camera per entry of ``uv`` to the same 3D calibration points.

    Parameters
    ----------
    points : array_like, shape (N, 3)
        Calibration-object points (mm), in the frame the calibration will have.
    uv : mapping name -> array_like of shape (N, 2)
        Each camera's image of the points (OpenCV pixels), NaN rows where not seen.
    image_sizes : mapping name -> (width, height), optional
    refine : bool
        Minimise the reprojection error after the linear DLT (see :func:`fit_dlt`).

    Returns
    -------
    Calibration
        Cameras in the order of ``uv`` with ``rms_px``, ``mean_px`` and ``n_points`` stats.
    """
    sizes = image_sizes or {}
    cams = []
    for name, obs in uv.items():
        fit = fit_dlt(points, obs, refine=refine, name=f"camera {name!r}")
        w, h = sizes.get(name, (None, None))
        stats = {"rms_px": fit.rms_px, "mean_px": fit.mean_px, "n_points": fit.n_points}
        cams.append(Camera(name, fit.dlt, w, h, stats))
    return Calibration(tuple(cams))
