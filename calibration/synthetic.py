"""Synthetic camera rigs and wand recordings with exact ground truth (for tests and demos).

The default rig imitates the lab's (docs/reference.md, "The experiment"): three near-orthogonal
cameras named after the plane they image (``xy`` looks down, ``xz`` and ``yz`` look
horizontally), 512x512 px, focal length ≈ 6000 px, ≈ 40 µm per pixel at the centre of the
volume, perspective projection. Each camera is perturbed a little (tilt, distance, focal length,
principal point) from a seed so that nothing downstream can rely on exact orthogonality.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .conventions import OPENCV, PixelConvention, convert_points
from .dlt import dlt_from_pinhole, project
from .model import Calibration, Camera

__all__ = ["LAB_VIEWS", "WandRecording", "lab_rig", "simulate_wand"]

#: The lab's orthogonal views: rows are the camera axes (right, down, forward) in lab
#: coordinates (z up).
LAB_VIEWS = {
    "xy": np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]]),  # from above, looking down
    "xz": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),  # from -y, looking along +y
    "yz": np.array([[0.0, 1, 0], [0, 0, -1], [-1, 0, 0]]),  # from +x, looking along -x
}


def lab_rig(
    seed: int = 0,
    *,
    names: tuple[str, ...] = ("xy", "xz", "yz"),
    size: tuple[int, int] = (512, 512),
    focal_px: float = 6000.0,
    mm_per_px: float = 0.04,
    tilt_deg: float = 2.0,
    focal_sd: float = 0.02,
    principal_sd_px: float = 4.0,
    centre: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> Calibration:
    """A three-camera rig like the lab's, perturbed reproducibly from ``seed``.

    Parameters
    ----------
    seed : int
        Seed of the perturbations; the same seed gives the same rig.
    names : tuple of str
        Subset of ``xy``, ``xz``, ``yz``.
    size : (width, height)
        Image size (px).
    focal_px : float
        Nominal focal length (px).
    mm_per_px : float
        Image scale at the volume centre; sets the camera distance ``focal_px * mm_per_px``.
    tilt_deg : float
        Standard deviation of each camera's random rotation away from the ideal view (deg).
    focal_sd : float
        Relative standard deviation of the focal lengths.
    principal_sd_px : float
        Standard deviation of the principal point about the image centre (px).
    centre : (x, y, z)
        Point the cameras look at (mm).

    Returns
    -------
    Calibration
        Cameras in OpenCV pixels, ``up = +z``.
    """
    rng = np.random.default_rng(seed)
    w, h = size
    distance = focal_px * mm_per_px
    cams = []
    for name in names:
        tilt = Rotation.from_rotvec(np.deg2rad(tilt_deg) * rng.standard_normal(3)).as_matrix()
        r = tilt @ LAB_VIEWS[name]
        f = focal_px * (1 + focal_sd * rng.standard_normal())
        cx, cy = (w - 1) / 2 + principal_sd_px * rng.standard_normal(2)
        k = np.array([[f, 0, cx], [0, f, cy], [0, 0, 1.0]])
        c = np.asarray(centre) - distance * (1 + 0.02 * rng.standard_normal()) * r[2]
        cams.append(Camera(name, dlt_from_pinhole(k, r, c), width=w, height=h))
    return Calibration(tuple(cams))


@dataclass(frozen=True, eq=False)
class WandRecording:
    """A simulated wand recording and its truth.

    Attributes
    ----------
    uv : numpy.ndarray, shape (n_frames, 2, n_cameras, 2)
        Observed wand ends, in ``convention`` pixels, NaN where not seen.
    points : numpy.ndarray, shape (n_frames, 2, 3)
        True 3D wand ends (mm).
    outliers : numpy.ndarray of bool, shape (n_frames, 2, n_cameras)
        Observations replaced by gross errors.
    length : float
        True wand length (mm).
    convention : PixelConvention
    """

    uv: np.ndarray
    points: np.ndarray
    outliers: np.ndarray
    length: float
    convention: PixelConvention = OPENCV

    def to_columns(self) -> dict[str, np.ndarray]:
        """The observations as DLTdv/easyWand columns ``pt1_cam1_X, pt1_cam1_Y, …``."""
        cols = {}
        for p in range(2):
            for c in range(self.uv.shape[2]):
                cols[f"pt{p + 1}_cam{c + 1}_X"] = self.uv[:, p, c, 0]
                cols[f"pt{p + 1}_cam{c + 1}_Y"] = self.uv[:, p, c, 1]
        return cols


def simulate_wand(
    calibration: Calibration,
    rng: np.random.Generator,
    *,
    n_frames: int = 200,
    length: float = 19.5,
    extent: float = 4.0,
    noise_px: float = 0.3,
    missing: float = 0.1,
    n_outliers: int = 5,
    outlier_px: tuple[float, float] = (15.0, 60.0),
    convention: PixelConvention = OPENCV,
) -> WandRecording:
    """Wave a rigid wand through the volume and digitize its ends in every camera.

    The wand centre is uniform in a cube of half-side ``extent`` around the origin, its
    direction uniform on the sphere; an end is seen by a camera when it projects inside the
    image. Then Gaussian noise, random dropouts and a few gross outliers are added.

    Parameters
    ----------
    calibration : Calibration
        Cameras with known image sizes.
    rng : numpy.random.Generator
    n_frames : int
    length : float
        Wand length (mm).
    extent : float
        Half-side of the cube of wand centres (mm).
    noise_px : float
        Standard deviation of the digitizing noise per coordinate (px).
    missing : float
        Fraction of visible observations dropped at random.
    n_outliers : int
        Observations displaced by ``outlier_px`` (a uniform range of distances, px).
    convention : PixelConvention
        Pixel convention of the returned observations.

    Returns
    -------
    WandRecording
    """
    centre = rng.uniform(-extent, extent, size=(n_frames, 3))
    d = rng.standard_normal((n_frames, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ends = np.stack([centre - 0.5 * length * d, centre + 0.5 * length * d], axis=1)
    uv = project(calibration.dlt, ends.reshape(-1, 3))  # (n_cams, n_frames*2, 2)
    uv = uv.reshape(len(calibration.cameras), n_frames, 2, 2).transpose(1, 2, 0, 3).copy()
    for c, cam in enumerate(calibration.cameras):
        u, v = uv[:, :, c, 0], uv[:, :, c, 1]
        outside = (u < 0) | (v < 0) | (u > cam.width - 1) | (v > cam.height - 1)
        uv[:, :, c][outside] = np.nan
    uv += noise_px * rng.standard_normal(uv.shape)
    seen = np.flatnonzero(np.isfinite(uv[..., 0]).ravel())
    drop = rng.choice(seen, size=round(missing * len(seen)), replace=False)
    flat = uv.reshape(-1, 2)
    flat[drop] = np.nan
    outliers = np.zeros(uv.shape[:3], dtype=bool)
    seen = np.flatnonzero(np.isfinite(flat[:, 0]))
    bad = rng.choice(seen, size=min(n_outliers, len(seen)), replace=False)
    angle = rng.uniform(0, 2 * np.pi, len(bad))
    dist = rng.uniform(*outlier_px, len(bad))
    flat[bad] += np.column_stack([np.cos(angle), np.sin(angle)]) * dist[:, None]
    outliers.reshape(-1)[bad] = True
    if convention != OPENCV:
        for c, cam in enumerate(calibration.cameras):
            uv[:, :, c] = convert_points(uv[:, :, c], OPENCV, convention, cam.height)
    return WandRecording(uv=uv, points=ends, outliers=outliers, length=length,
                         convention=convention)
