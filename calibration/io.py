"""Calibration files: ``calibration.toml``, Hedrick-family DLT CSVs, digitized-point CSVs.

Every reader converts pixel conventions once, here, so that everything inside hullrec works in
OpenCV pixels (:data:`calibration.conventions.OPENCV`). Every error names the file.
"""

from __future__ import annotations

import logging
import math
import os
import re
import tempfile
import tomllib
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .conventions import OPENCV, PixelConvention, convert_dlt, convert_points
from .dlt import check_rig
from .errors import CalibrationError
from .model import Calibration, Camera

__all__ = [
    "HEDRICK",
    "DigitizedPoints",
    "atomic_write_bytes",
    "atomic_write_text",
    "read_calibration",
    "read_dltdv_points",
    "read_hedrick_csv",
    "read_points_csv",
    "write_calibration",
    "write_hedrick_csv",
]

log = logging.getLogger(__name__)

#: The default pixel convention of Hedrick-family coefficient files (DLTdv7, easyWand, Argus).
HEDRICK = PixelConvention("bottom-left", 1)

FORMAT = "hullrec-calibration"
VERSION = 1


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write a file atomically: a temporary file in the same folder, then a rename.

    A run killed midway leaves the old file (or none), never a half-written one.

    Raises
    ------
    OSError
        The file cannot be written; the error names ``path`` (not the temporary file).
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes the file private; use the usual mode
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """:func:`atomic_write_bytes` of UTF-8 text with ``\\n`` line ends."""
    atomic_write_bytes(path, text.encode("utf-8"))


def read_toml(path: str | os.PathLike, error=CalibrationError, what: str = "file") -> dict:
    """Load a TOML file; a missing, unreadable or invalid file raises ``error`` with a
    one-line message naming the file."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise error(f"{path}: {what} not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML ({exc})") from None
    except UnicodeDecodeError:
        raise error(f"{path}: not valid TOML (not UTF-8 text)") from None
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror})") from None


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _fmt(x: float) -> str:
    """A float as TOML, to full double precision."""
    x = float(x)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return repr(x)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        return _fmt(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    raise TypeError(f"cannot write {type(v).__name__} to calibration.toml")


def write_calibration(
    path: str | os.PathLike,
    calibration: Calibration,
    *,
    convention: PixelConvention = OPENCV,
    comment: str | None = None,
) -> None:
    """Write ``calibration.toml`` (docs/conventions.md, "calibration.toml"), atomically, in
    full precision.

    Parameters
    ----------
    path : path-like
    calibration : Calibration
    convention : PixelConvention
        Pixel convention to write the coefficients in (default OpenCV: top-left, 0). A
        bottom-left convention needs every camera's height.
    comment : str, optional
        Written as ``#`` comment lines at the top of the file.
    """
    lines = []
    if comment:
        lines += [f"# {line}".rstrip() for line in comment.splitlines()]
    lines += [
        f'format = "{FORMAT}"',
        f"version = {VERSION}",
        f"units = {_toml_value(calibration.units)}",
        "up = [" + ", ".join(_fmt(u) for u in calibration.up) + "]",
    ]
    for cam in calibration.cameras:
        dlt = convert_dlt(cam.dlt, OPENCV, convention, cam.height)
        lines += ["", "[[cameras]]", f"name = {_toml_value(cam.name)}"]
        if cam.width is not None:
            lines.append(f"width = {int(cam.width)}")
        if cam.height is not None:
            lines.append(f"height = {int(cam.height)}")
        lines += [
            f'pixel_origin = "{convention.origin}"',
            f"first_pixel = {convention.first_pixel}",
            "dlt = [" + ", ".join(_fmt(c) for c in dlt) + "]",
        ]
        for key, val in cam.stats.items():
            if re.fullmatch(r"[A-Za-z0-9_]+", key):
                lines.append(f"{key} = {_toml_value(val)}")
    atomic_write_text(path, "\n".join(lines) + "\n")


def _positive_int(value, what, where):
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise CalibrationError(f"{where}: {what} must be a positive integer, got {value!r}")
    return value


def read_calibration(path: str | os.PathLike) -> Calibration:
    """Read ``calibration.toml``, converting coefficients to OpenCV pixels.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    Calibration

    Raises
    ------
    CalibrationError
        Missing file, TOML syntax error, wrong format or version, bad camera entries; the
        message names the file.
    """
    path = Path(path)
    doc = read_toml(path, CalibrationError, "calibration file")
    if doc.get("format") != FORMAT:
        raise CalibrationError(f"{path}: format must be {FORMAT!r}, got {doc.get('format')!r}")
    if doc.get("version") != VERSION:
        raise CalibrationError(
            f"{path}: unsupported calibration version {doc.get('version')!r} (expected {VERSION})"
        )
    units = doc.get("units", "mm")
    if units != "mm":
        raise CalibrationError(f"{path}: units must be 'mm', got {units!r}")
    entries = doc.get("cameras")
    if not isinstance(entries, list) or not entries:
        raise CalibrationError(f"{path}: no [[cameras]] entries")
    cameras = []
    known = {"name", "width", "height", "pixel_origin", "first_pixel", "dlt"}
    for i, entry in enumerate(entries):
        where = f"{path}: camera {i + 1}"
        name = entry.get("name")
        if not isinstance(name, str) or not name:
            raise CalibrationError(f"{where}: missing 'name'")
        where = f"{path}: camera {name!r}"
        width = _positive_int(entry.get("width"), "width", where)
        height = _positive_int(entry.get("height"), "height", where)
        try:
            conv = PixelConvention(
                entry.get("pixel_origin", "top-left"), entry.get("first_pixel", 0)
            )
            dlt = np.asarray(entry.get("dlt"), dtype=float)
            if dlt.shape != (11,):
                raise CalibrationError(f"'dlt' must be a list of 11 numbers, got {dlt.size}")
            dlt = convert_dlt(dlt, conv, OPENCV, height)
            stats = {
                k: v
                for k, v in entry.items()
                if k not in known and isinstance(v, int | float) and not isinstance(v, bool)
            }
            cameras.append(Camera(name, dlt, width, height, stats))
        except (CalibrationError, TypeError, ValueError) as exc:
            raise CalibrationError(f"{where}: {_unprefixed(exc, name)}") from None
    try:
        calib = Calibration(tuple(cameras), up=doc.get("up", [0.0, 0.0, 1.0]), units=units)
        _checked(path, calib)
    except CalibrationError as exc:
        raise CalibrationError(f"{path}: {exc}") from None
    return calib


def _checked(path: Path, calib: Calibration) -> None:
    """:func:`calibration.check_rig` on a calibration read from ``path``; warnings logged."""
    for warning in check_rig([c.dlt for c in calib.cameras], calib.names):
        log.warning("%s: %s", path, warning)


def _unprefixed(exc: Exception, name: str) -> str:
    """An error's message without the ``camera 'NAME': `` its caller is about to add."""
    msg, prefix = str(exc), f"camera {name!r}: "
    return msg[len(prefix):] if msg.startswith(prefix) else msg


def _image_sizes(sizes, names):
    """Per-camera (width, height) from one (w, h) pair, a mapping or a sequence."""
    if sizes is None:
        return {n: (None, None) for n in names}
    if isinstance(sizes, Mapping):
        return {n: tuple(sizes.get(n, (None, None))) for n in names}
    sizes = list(sizes)
    if len(sizes) == 2 and all(isinstance(s, int | np.integer) for s in sizes):
        return {n: (int(sizes[0]), int(sizes[1])) for n in names}
    if len(sizes) != len(names):
        raise CalibrationError(f"got {len(sizes)} image sizes for {len(names)} cameras")
    return {n: tuple(s) for n, s in zip(names, sizes, strict=True)}


def read_hedrick_csv(
    path: str | os.PathLike,
    *,
    names: Sequence[str] | None = None,
    convention: PixelConvention = HEDRICK,
    image_size=None,
) -> Calibration:
    """Read a Hedrick-family DLT coefficient CSV (11 rows × n cameras, no header).

    Parameters
    ----------
    path : path-like
    names : sequence of str, optional
        Camera names in column order; default ``cam1 .. camN``.
    convention : PixelConvention
        Pixel convention of the coefficients; default bottom-left, first pixel 1.
    image_size : (width, height), mapping name -> (width, height), or list of them, optional
        Needed to convert a bottom-left convention (the height) and stored in the result.

    Returns
    -------
    Calibration
        With ``up = +z`` (these files carry no up direction).
    """
    path = Path(path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # an empty file: the shape says so
            table = np.loadtxt(path, delimiter=",", ndmin=2)
    except FileNotFoundError:
        raise CalibrationError(f"{path}: coefficient file not found") from None
    except (ValueError, OSError) as exc:
        raise CalibrationError(f"{path}: not a numeric CSV of DLT coefficients ({exc})") from None
    if table.shape[0] != 11:
        if table.shape[1] == 11:
            raise CalibrationError(
                f"{path}: has {table.shape[0]} rows of 11 values; a Hedrick coefficient file "
                "has 11 rows and one column per camera (transpose it)"
            )
        raise CalibrationError(f"{path}: expected 11 rows (one column per camera), got "
                               f"{table.shape[0]} rows × {table.shape[1]} columns")
    n = table.shape[1]
    names = list(names) if names is not None else [f"cam{i + 1}" for i in range(n)]
    if len(names) != n:
        raise CalibrationError(
            f"{path}: has {n} camera column(s) but {len(names)} camera name(s) were given "
            f"({', '.join(names)})"
        )
    if not np.all(np.isfinite(table)):
        raise CalibrationError(f"{path}: contains NaN or empty coefficients")
    sizes = _image_sizes(image_size, names)
    cams = []
    for j, name in enumerate(names):
        w, h = sizes[name]
        try:
            dlt = convert_dlt(table[:, j], convention, OPENCV, h)
            cams.append(Camera(name, dlt, w, h))
        except CalibrationError as exc:
            raise CalibrationError(f"{path}: camera {name!r}: {_unprefixed(exc, name)}") \
                from None
    try:
        calib = Calibration(tuple(cams))
        _checked(path, calib)
    except CalibrationError as exc:
        raise CalibrationError(f"{path}: {exc}") from None
    return calib


def write_hedrick_csv(
    path: str | os.PathLike,
    calibration: Calibration,
    *,
    convention: PixelConvention = HEDRICK,
) -> None:
    """Write a Hedrick-family coefficient CSV (11 rows × n cameras, full precision).

    The file carries neither names nor image sizes nor ``up``; a bottom-left convention needs
    each camera's height.
    """
    cols = []
    for cam in calibration.cameras:
        try:
            cols.append(convert_dlt(cam.dlt, OPENCV, convention, cam.height))
        except CalibrationError as exc:
            raise CalibrationError(f"{path}: camera {cam.name!r}: {exc}") from None
    table = np.stack(cols, axis=1)
    text = "\n".join(",".join(_fmt(x) for x in row) for row in table) + "\n"
    atomic_write_text(path, text)


@dataclass(frozen=True, eq=False)
class DigitizedPoints:
    """Points digitized in several cameras over frames (DLTdv, easyWand, Argus layout).

    Attributes
    ----------
    uv : numpy.ndarray, shape (n_frames, n_points, n_cameras, 2)
        Image coordinates as in the file (its pixel convention), NaN where not digitized.
    points : tuple of str
        Point names in file order (``pt1``, ``pt2`` or the DLTdv8 names).
    """

    uv: np.ndarray
    points: tuple[str, ...]

    @property
    def n_cameras(self) -> int:
        return self.uv.shape[2]


_DLTDV_COLUMN = re.compile(r"^(?P<point>.+?)_cam(?P<cam>\d+)_(?P<coord>[XYUV])$", re.IGNORECASE)


def read_dltdv_points(path: str | os.PathLike, *, n_cameras: int | None = None) -> DigitizedPoints:
    """Read a DLTdv/easyWand digitized-point CSV.

    Both header styles: ``pt1_cam1_X, pt1_cam1_Y, pt1_cam2_X, …`` (DLTdv5-7, easyWand) and
    ``<name>_cam1_U, <name>_cam1_V, …`` (DLTdv8). One row per frame; empty or NaN cells are
    points not digitized.

    Parameters
    ----------
    path : path-like
    n_cameras : int, optional
        Expected camera count; a mismatch is an error.

    Returns
    -------
    DigitizedPoints
    """
    path = Path(path)
    try:
        df = pd.read_csv(path, skipinitialspace=True)
    except FileNotFoundError:
        raise CalibrationError(f"{path}: file not found") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, OSError) as exc:
        raise CalibrationError(f"{path}: cannot parse as CSV ({exc})") from None
    cols = [str(c).strip() for c in df.columns]
    parsed = [_DLTDV_COLUMN.match(c) for c in cols]
    unknown = [c for c, m in zip(cols, parsed, strict=True) if m is None]
    if unknown:
        raise CalibrationError(
            f"{path}: unknown column(s) {', '.join(unknown[:4])}; expected DLTdv columns like "
            "pt1_cam1_X, pt1_cam1_Y (or name_cam1_U, name_cam1_V)"
        )
    points: list[str] = []
    cams = set()
    for m in parsed:
        if m["point"] not in points:
            points.append(m["point"])
        cams.add(int(m["cam"]))
    n_cam = max(cams)
    if sorted(cams) != list(range(1, n_cam + 1)):
        raise CalibrationError(f"{path}: camera numbers must run 1..N, got {sorted(cams)}")
    if n_cameras is not None and n_cam != n_cameras:
        raise CalibrationError(
            f"{path}: has columns for {n_cam} camera(s) but the calibration has {n_cameras}"
        )
    try:
        values = df.apply(pd.to_numeric, errors="raise").to_numpy(dtype=float)
    except (ValueError, TypeError) as exc:
        raise CalibrationError(f"{path}: non-numeric values ({exc})") from None
    uv = np.full((len(df), len(points), n_cam, 2), np.nan)
    filled = np.zeros(uv.shape[1:], dtype=bool)
    for j, m in enumerate(parsed):
        p, c = points.index(m["point"]), int(m["cam"]) - 1
        k = 0 if m["coord"].upper() in "XU" else 1
        if filled[p, c, k]:
            raise CalibrationError(f"{path}: column {cols[j]} appears twice")
        filled[p, c, k] = True
        uv[:, p, c, k] = values[:, j]
    missing = [f"{points[p]}_cam{c + 1}" for p, c in zip(*np.nonzero(~filled.all(axis=2)),
                                                          strict=True)]
    if missing:
        raise CalibrationError(f"{path}: missing X or Y column for {', '.join(missing[:4])}")
    # a point is digitized only when both coordinates are
    uv[~np.all(np.isfinite(uv), axis=-1)] = np.nan
    return DigitizedPoints(uv=uv, points=tuple(points))


def read_points_csv(
    path: str | os.PathLike,
    *,
    convention: PixelConvention = OPENCV,
    heights: int | Mapping[str, int] | None = None,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Read a calibration-object ``POINTS.csv`` (docs/conventions.md, "Files").

    Columns ``x, y, z`` (mm), then ``<camera>_u, <camera>_v`` per camera; empty/NaN where a
    camera does not see a point.

    Parameters
    ----------
    path : path-like
    convention : PixelConvention
        Pixel convention of the ``u, v`` columns; converted to OpenCV pixels.
    heights : int or mapping name -> int, optional
        Image height of every camera, or per camera; needed for a bottom-left convention.

    Returns
    -------
    points : numpy.ndarray, shape (N, 3)
    uv : dict name -> numpy.ndarray of shape (N, 2)
        In camera column order, OpenCV pixels.
    """
    path = Path(path)
    try:
        df = pd.read_csv(path, skipinitialspace=True)
    except FileNotFoundError:
        raise CalibrationError(f"{path}: file not found") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, OSError) as exc:
        raise CalibrationError(f"{path}: cannot parse as CSV ({exc})") from None
    cols = [str(c).strip() for c in df.columns]
    df.columns = cols
    if cols[:3] != ["x", "y", "z"]:
        raise CalibrationError(f"{path}: the first columns must be x, y, z; got {cols[:3]}")
    names: list[str] = []
    for c in cols[3:]:
        m = re.fullmatch(r"(.+)_([uv])", c)
        if m is None:
            raise CalibrationError(
                f"{path}: unknown column {c!r}; camera columns are <camera>_u, <camera>_v"
            )
        if m[1] not in names:
            names.append(m[1])
    if not names:
        raise CalibrationError(f"{path}: no camera columns (<camera>_u, <camera>_v)")
    for n in names:
        for k in ("u", "v"):
            if f"{n}_{k}" not in cols:
                raise CalibrationError(f"{path}: camera {n!r} has no {n}_{k} column")
    try:
        values = df.apply(pd.to_numeric, errors="raise")
    except (ValueError, TypeError) as exc:
        raise CalibrationError(f"{path}: non-numeric values ({exc})") from None
    xyz = np.array(values[["x", "y", "z"]], dtype=float)
    bad = np.flatnonzero(~np.all(np.isfinite(xyz), axis=1))
    if len(bad):
        rows = ", ".join(str(int(i) + 2) for i in bad[:5])
        raise CalibrationError(f"{path}: x, y, z missing or NaN on line(s) {rows}")
    uv = {}
    for n in names:
        obs = np.array(values[[f"{n}_u", f"{n}_v"]], dtype=float)
        obs[~np.all(np.isfinite(obs), axis=1)] = np.nan
        h = heights.get(n) if isinstance(heights, Mapping) else heights
        try:
            uv[n] = convert_points(obs, convention, OPENCV, h)
        except CalibrationError as exc:
            raise CalibrationError(f"{path}: camera {n!r}: {exc}") from None
    return xyz, uv
