"""Calibration jobs at the file level: the work behind ``hullrec calibrate``.

Each job reads its inputs, runs the pure computation of :mod:`calibration` and returns the
result with a printable table; the command line writes the file.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from calibration import (
    HEDRICK,
    OPENCV,
    Calibration,
    CalibrationError,
    PixelConvention,
    WandCalibration,
    align_from_axis_points,
    calibrate_wand,
    convert_points,
    fit_cameras,
    read_calibration,
    read_dltdv_points,
    read_hedrick_csv,
    read_points_csv,
    transform_calibration,
    triangulate,
    write_calibration,
    write_hedrick_csv,
)

__all__ = [
    "CalibrationJob",
    "calibrate_points_file",
    "calibrate_wand_files",
    "camera_table",
    "convert_calibration_file",
]


@dataclass(frozen=True, eq=False)
class CalibrationJob:
    """A calibration and what to tell the user about it."""

    calibration: Calibration
    lines: tuple[str, ...]


def camera_table(calibration: Calibration) -> list[str]:
    """Per-camera error table: RMS per coordinate (easyWand), mean distance (Argus), count."""
    rows = [f"{'camera':<10} {'rms_px':>8} {'mean_px':>8} {'points':>7} {'focal_px':>9}"]
    for cam in calibration.cameras:
        s = cam.stats
        focal = s.get("focal_px")
        rows.append(
            f"{cam.name:<10} {s.get('rms_px', float('nan')):>8.3f} "
            f"{s.get('mean_px', float('nan')):>8.3f} {int(s.get('n_points', 0)):>7d} "
            + (f"{focal:>9.1f}" if focal is not None else f"{'':>9}")
        )
    return rows


def calibrate_points_file(
    path: str | os.PathLike,
    *,
    convention: PixelConvention = OPENCV,
    image_size: tuple[int, int] | None = None,
    up: tuple[float, float, float] | None = None,
) -> CalibrationJob:
    """Fit every camera of a ``POINTS.csv`` calibration-object file (docs/conventions.md,
    "Files")."""
    height = image_size[1] if image_size is not None else None
    xyz, uv = read_points_csv(path, convention=convention, heights=height)
    sizes = {n: image_size for n in uv} if image_size is not None else None
    try:
        calib = fit_cameras(xyz, uv, image_sizes=sizes)
    except CalibrationError as exc:
        raise CalibrationError(f"{path}: {exc}") from None
    if up is not None:
        calib = Calibration(calib.cameras, up=up)
    return CalibrationJob(calib, tuple(camera_table(calib)))


def _to_opencv(uv: np.ndarray, convention: PixelConvention, height: int | None) -> np.ndarray:
    try:
        return convert_points(uv, convention, OPENCV, height)
    except CalibrationError as exc:
        raise CalibrationError(f"{exc} (give --image-size)") from None


def calibrate_wand_files(
    wand_path: str | os.PathLike,
    wand_length: float,
    *,
    image_size: tuple[int, int],
    focal_px: float = 6000.0,
    names: tuple[str, ...] | None = None,
    convention: PixelConvention = HEDRICK,
    unpaired_path: str | os.PathLike | None = None,
    axis_path: str | os.PathLike | None = None,
    up: tuple[float, float, float] | None = None,
    fit_focal: bool = True,
    fit_principal_point: bool = False,
) -> tuple[CalibrationJob, WandCalibration]:
    """Wand calibration from DLTdv/easyWand files, with optional axis alignment.

    Parameters
    ----------
    wand_path : path-like
        Paired wand file: ``pt1_camK_X, pt1_camK_Y, pt2_camK_X, pt2_camK_Y`` per camera.
    wand_length : float
        mm.
    image_size : (width, height)
        Of every camera (px).
    convention : PixelConvention
        Pixel convention of all the digitized files (default DLTdv/easyWand: bottom-left, 1).
    unpaired_path : path-like, optional
        Background points: every point column group is one more 3D point per row.
    axis_path : path-like, optional
        Axis points, DLTdv layout, averaged over rows: 2 points = origin, +z; 3 points =
        origin, +x, +y; 4 points = origin, +x, +y, +z.
    up : (ux, uy, uz), optional
        Lab up direction in the final frame; default +z when axis points give z, else unset
        (+z is written, and a note says the frame is not gravity-aligned).
    """
    height = image_size[1]
    digitized = read_dltdv_points(wand_path)
    if len(digitized.points) != 2:
        raise CalibrationError(
            f"{wand_path}: a paired wand file has exactly 2 points per camera "
            f"(pt1, pt2), found {len(digitized.points)}: {', '.join(digitized.points)}"
        )
    n_cams = digitized.n_cameras
    names = tuple(names) if names else tuple(f"cam{i + 1}" for i in range(n_cams))
    if len(names) != n_cams:
        raise CalibrationError(
            f"{wand_path}: has {n_cams} camera(s) but {len(names)} name(s) were given "
            f"({', '.join(names)})"
        )
    wand_uv = _to_opencv(digitized.uv, convention, height)
    unpaired = None
    if unpaired_path is not None:
        dp = read_dltdv_points(unpaired_path, n_cameras=n_cams)
        unpaired = _to_opencv(dp.uv.reshape(-1, n_cams, 2), convention, height)
    try:
        result = calibrate_wand(
            wand_uv, wand_length, image_sizes=[image_size] * n_cams, focal_px=focal_px,
            names=names, unpaired_uv=unpaired, fit_focal=fit_focal,
            fit_principal_point=fit_principal_point,
        )
    except CalibrationError as exc:
        raise CalibrationError(f"{wand_path}: {exc}") from None
    calib = result.calibration
    notes = []
    if axis_path is not None:
        calib = _align_to_axis_file(calib, axis_path, convention, height)
        notes.append(f"frame aligned to the axis points of {axis_path}")
    elif up is None:
        notes.append(
            "no axis points: the frame is the first camera's, centred on the wand points; "
            "give --axis or --up for a gravity-aligned frame"
        )
    if up is not None:
        calib = Calibration(calib.cameras, up=up)
    lengths = result.wand_lengths[np.isfinite(result.wand_lengths)]
    lines = [
        *camera_table(calib),
        f"wand: {len(lengths)} frames with both ends, length {np.mean(lengths):.4f} ± "
        f"{np.std(lengths):.4f} mm (nominal {wand_length:g}), wand score {result.wand_score:.3f}",
        f"outliers rejected: {result.n_outliers}",
        *notes,
    ]
    return CalibrationJob(calib, tuple(lines)), result


def _align_to_axis_file(calib, axis_path, convention, height):
    dp = read_dltdv_points(axis_path, n_cameras=len(calib.cameras))
    uv = _to_opencv(dp.uv, convention, height)  # (rows, n_points, n_cams, 2)
    n_rows, n_pts = uv.shape[:2]
    tri = triangulate(calib.dlt, uv.reshape(-1, len(calib.cameras), 2).transpose(1, 0, 2))
    pts = tri.points.reshape(n_rows, n_pts, 3)
    if np.all(np.isnan(pts), axis=(0, 2)).any():
        raise CalibrationError(
            f"{axis_path}: every axis point must be digitized in at least two cameras"
        )
    mean = np.nanmean(pts, axis=0)
    keys = {2: ("z",), 3: ("x", "y"), 4: ("x", "y", "z")}.get(n_pts)
    if keys is None:
        raise CalibrationError(
            f"{axis_path}: expected 2 (origin, +z), 3 (origin, +x, +y) or 4 (origin, +x, +y, "
            f"+z) axis points, found {n_pts}"
        )
    sim = align_from_axis_points(mean[0], **dict(zip(keys, mean[1:], strict=True)))
    return replace(transform_calibration(calib, sim), up=np.array([0.0, 0.0, 1.0]))


def _is_csv(path) -> bool:
    return Path(path).suffix.lower() in (".csv", ".txt", ".dat")


def convert_calibration_file(
    src: str | os.PathLike,
    dst: str | os.PathLike,
    *,
    names: tuple[str, ...] | None = None,
    convention: PixelConvention = HEDRICK,
    image_size: tuple[int, int] | None = None,
) -> Calibration:
    """Convert between ``calibration.toml`` and a Hedrick-family coefficient CSV.

    The file type is chosen by extension (``.toml``; ``.csv``). ``convention`` is that of the
    CSV side (default bottom-left, first pixel 1); ``image_size`` fills in what a CSV lacks.
    """
    for path in (src, dst):
        if not (_is_csv(path) or Path(path).suffix.lower() == ".toml"):
            raise CalibrationError(f"{path}: unknown calibration file type (use .toml or .csv)")
    if _is_csv(src):
        calib = read_hedrick_csv(src, names=names, convention=convention, image_size=image_size)
    else:
        calib = read_calibration(src)
        if names:
            calib = calib.select(names)
        if image_size is not None:
            cams = tuple(
                replace(c, width=c.width or image_size[0], height=c.height or image_size[1])
                for c in calib.cameras
            )
            calib = replace(calib, cameras=cams)
    if _is_csv(dst):
        write_hedrick_csv(dst, calib, convention=convention)
    else:
        write_calibration(dst, calib)
    return calib
