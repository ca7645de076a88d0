"""A calibrated camera rig: named DLT cameras, image sizes and the lab's up direction."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from .errors import CalibrationError

__all__ = ["Calibration", "Camera"]


@dataclass(frozen=True, eq=False)
class Camera:
    """One DLT camera.

    Attributes
    ----------
    name : str
        Matches the movie files of this camera (``xy.cine``, ``xy_001.cine``, ``xy/``).
    dlt : numpy.ndarray, shape (11,)
        Coefficients in hullrec's internal pixel convention (OpenCV: origin at the centre of
        the top-left pixel, ``v`` down). Files in other conventions are converted on reading.
    width, height : int or None
        Image size in pixels, when known.
    stats : Mapping[str, float]
        Optional fit statistics (``rms_px``, ``mean_px``, ``n_points``, ...).
    """

    name: str
    dlt: np.ndarray
    width: int | None = None
    height: int | None = None
    stats: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        dlt = np.asarray(self.dlt, dtype=float).reshape(-1)
        if dlt.shape != (11,):
            raise CalibrationError(
                f"camera {self.name!r}: a DLT camera has 11 coefficients, got {dlt.size}"
            )
        if not np.all(np.isfinite(dlt)):
            raise CalibrationError(f"camera {self.name!r}: DLT coefficients are not all finite")
        dlt.setflags(write=False)
        object.__setattr__(self, "dlt", dlt)
        object.__setattr__(self, "stats", dict(self.stats))


@dataclass(frozen=True, eq=False)
class Calibration:
    """A set of cameras sharing one 3D frame.

    Attributes
    ----------
    cameras : tuple of Camera
    up : numpy.ndarray, shape (3,)
        Unit vector of the lab's up direction (against gravity) in the calibration frame;
        ``(0, 0, 1)`` when the calibration frame is already z-up.
    units : str
        Length unit of the 3D frame; hullrec works in millimetres.
    """

    cameras: tuple[Camera, ...]
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    units: str = "mm"

    def __post_init__(self) -> None:
        cams = tuple(self.cameras)
        if not cams:
            raise CalibrationError("a calibration needs at least one camera")
        names = [c.name for c in cams]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise CalibrationError(f"camera names must be unique, repeated: {', '.join(dup)}")
        up = np.asarray(self.up, dtype=float).reshape(-1)
        norm = np.linalg.norm(up) if up.shape == (3,) else 0.0
        if not np.isfinite(norm) or norm == 0:
            raise CalibrationError(f"'up' must be a non-zero 3-vector, got {self.up!r}")
        up = up / norm
        up.setflags(write=False)
        object.__setattr__(self, "cameras", cams)
        object.__setattr__(self, "up", up)

    @property
    def names(self) -> tuple[str, ...]:
        """Camera names, in order."""
        return tuple(c.name for c in self.cameras)

    @property
    def dlt(self) -> np.ndarray:
        """Stacked coefficients, shape (n_cameras, 11), internal pixel convention."""
        return np.stack([c.dlt for c in self.cameras])

    def camera(self, name: str) -> Camera:
        """The camera called ``name``."""
        for c in self.cameras:
            if c.name == name:
                return c
        raise CalibrationError(
            f"no camera named {name!r} in the calibration (cameras: {', '.join(self.names)})"
        )

    def select(self, names) -> Calibration:
        """A calibration with only the named cameras, in the given order."""
        return replace(self, cameras=tuple(self.camera(n) for n in names))
