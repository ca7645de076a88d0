"""The calibration's 3D frame: similarity transforms, gravity alignment, axis points.

A similarity ``X' = s R X + t`` moves a whole calibration to a new frame exactly: the projection
matrices are multiplied by the inverse transform, so every camera images the same physical
point at the same pixel before and after.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .dlt import dlt_from_matrix, dlt_to_matrix
from .errors import CalibrationError
from .model import Calibration

__all__ = [
    "Similarity",
    "align_from_axis_points",
    "fit_similarity",
    "rotation_to_up",
    "to_z_up",
    "transform_calibration",
]


@dataclass(frozen=True, eq=False)
class Similarity:
    """``X' = scale · R · X + t``.

    Attributes
    ----------
    R : numpy.ndarray, shape (3, 3)
        Proper rotation.
    t : numpy.ndarray, shape (3,)
        Translation, in the new frame's units.
    scale : float
    """

    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))
    scale: float = 1.0

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Transform points of shape (..., 3)."""
        return self.scale * np.asarray(points, dtype=float) @ np.asarray(self.R).T + self.t

    def inverse(self) -> Similarity:
        rt = np.asarray(self.R).T
        return Similarity(R=rt, t=-(rt @ self.t) / self.scale, scale=1.0 / self.scale)

    def matrix(self) -> np.ndarray:
        """The 4x4 homogeneous matrix of the transform."""
        m = np.eye(4)
        m[:3, :3] = self.scale * np.asarray(self.R)
        m[:3, 3] = self.t
        return m


def _unit(v, what):
    v = np.asarray(v, dtype=float).reshape(-1)
    n = np.linalg.norm(v) if v.shape == (3,) else 0.0
    if not np.isfinite(n) or n == 0:
        raise CalibrationError(f"{what} must be a finite non-zero 3-vector, got {v.tolist()}")
    return v / n


def rotation_to_up(up: np.ndarray) -> np.ndarray:
    """Smallest rotation that takes ``up`` to +z (docs/conventions.md, "Lab frame").

    Rotation about ``up × z`` by the angle between them; the identity when ``up`` is +z, and a
    half turn about x when ``up`` is -z.

    Parameters
    ----------
    up : array_like, shape (3,)
        Lab up direction in the calibration frame (need not be unit length).

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        ``R`` with ``R @ up / |up| == (0, 0, 1)``.
    """
    u = _unit(up, "up")
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(u, z)
    s, c = np.linalg.norm(axis), float(u @ z)
    if s < 1e-15:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * (kx @ kx)


def transform_calibration(calibration: Calibration, similarity: Similarity) -> Calibration:
    """Express a calibration in a new 3D frame, exactly.

    Parameters
    ----------
    calibration : Calibration
    similarity : Similarity
        Maps old-frame points to new-frame points.

    Returns
    -------
    Calibration
        Cameras that project new-frame points where the old cameras projected the old points;
        ``up`` rotated into the new frame. Fit statistics are kept (pixels are unchanged).
    """
    inv = similarity.inverse().matrix()
    cams = tuple(
        replace(c, dlt=dlt_from_matrix(dlt_to_matrix(c.dlt) @ inv)) for c in calibration.cameras
    )
    up = np.asarray(similarity.R) @ calibration.up
    return replace(calibration, cameras=cams, up=up)


def to_z_up(calibration: Calibration) -> tuple[Calibration, np.ndarray]:
    """Rotate a calibration so that its ``up`` is +z (no translation, no scaling).

    Returns
    -------
    calibration : Calibration
        With ``up = (0, 0, 1)``.
    R_up : numpy.ndarray, shape (3, 3)
        The rotation applied: ``X_lab = R_up @ X_calibration``.
    """
    r = rotation_to_up(calibration.up)
    return transform_calibration(calibration, Similarity(R=r)), r


def _proper(m: np.ndarray) -> np.ndarray:
    """Nearest rotation matrix to ``m`` (orthogonal Procrustes, determinant +1)."""
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


def align_from_axis_points(
    origin: np.ndarray,
    x: np.ndarray | None = None,
    y: np.ndarray | None = None,
    z: np.ndarray | None = None,
) -> Similarity:
    """The frame defined by axis points, as easyWand and Argus use them.

    ``origin`` becomes (0, 0, 0); each given point lies on its positive axis. With one axis
    point only ``z`` can define the frame (its x direction then follows the smallest rotation, as
    for ``up``); with two or three, the axes are the nearest orthonormal right-handed frame
    (orthogonal Procrustes) to the given directions.

    Parameters
    ----------
    origin, x, y, z : array_like, shape (3,)
        Points in the current calibration frame.

    Returns
    -------
    Similarity
        Rigid (scale 1) transform from the current frame to the axis frame.
    """
    o = np.asarray(origin, dtype=float)
    given = {k: v for k, v in (("x", x), ("y", y), ("z", z)) if v is not None}
    if not given:
        raise CalibrationError("axis alignment needs at least one axis point besides the origin")
    if set(given) in ({"x"}, {"y"}):
        raise CalibrationError(
            "one axis point defines the frame only when it is +z (the up direction)"
        )
    dirs = {k: _unit(np.asarray(v, dtype=float) - o, f"the +{k} axis point minus origin")
            for k, v in given.items()}
    if set(dirs) == {"z"}:
        r = rotation_to_up(dirs["z"])
    else:
        # complete the third axis from the two given, then fit a rotation to all three
        if "x" in dirs and "y" in dirs and "z" not in dirs:
            dirs["z"] = np.cross(dirs["x"], dirs["y"])
        elif "x" in dirs and "z" in dirs and "y" not in dirs:
            dirs["y"] = np.cross(dirs["z"], dirs["x"])
        elif "y" in dirs and "z" in dirs and "x" not in dirs:
            dirs["x"] = np.cross(dirs["y"], dirs["z"])
        old = np.stack([dirs["x"], dirs["y"], dirs["z"]])  # rows: new axes in old coordinates
        if abs(np.linalg.det(old)) < 1e-3:
            raise CalibrationError("the axis points are (nearly) collinear with the origin")
        r = _proper(old)
    return Similarity(R=r, t=-(r @ o), scale=1.0)


def fit_similarity(
    source: np.ndarray, target: np.ndarray, *, with_scale: bool = True
) -> Similarity:
    """Least-squares similarity taking ``source`` points onto ``target`` points (Umeyama).

    Parameters
    ----------
    source, target : array_like, shape (N, 3)
        Corresponding points; rows with NaN are ignored. At least three non-collinear.
    with_scale : bool
        Fit a scale too; otherwise a rigid transform.

    Returns
    -------
    Similarity
        ``target ≈ sim.apply(source)``.
    """
    a = np.asarray(source, dtype=float)
    b = np.asarray(target, dtype=float)
    ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
    a, b = a[ok], b[ok]
    if len(a) < 3:
        raise CalibrationError("a similarity fit needs at least 3 finite point pairs")
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    a0, b0 = a - ca, b - cb
    u, sv, vt = np.linalg.svd(b0.T @ a0)
    d = np.sign(np.linalg.det(u @ vt))
    dm = np.diag([1.0, 1.0, d])
    r = u @ dm @ vt
    s = float(np.sum(sv * np.diag(dm)) / np.sum(a0**2)) if with_scale else 1.0
    return Similarity(R=r, t=cb - s * (r @ ca), scale=s)

