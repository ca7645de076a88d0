"""Backlit high-speed camera images of posed meshes through DLT cameras.

Image formation, per camera: a bright background with smooth vignetting and a gentle gradient
(each camera its own level), multiplied by the transmission of every part in front of it::

    I = B(u, v) · mean over exposure samples of Π_parts (1 − a_part (1 − t_part))

where ``a_part`` is the part's anti-aliased pixel coverage (triangles filled with sub-pixel
precision on a supersampled canvas, then area-averaged) and ``t_part`` its transmission (dark
body and pin, translucent wings). Motion blur averages several instants within the exposure.
Then sensor noise (read noise and shot noise) and 8-bit quantisation. Projection is the exact
DLT, so geometry is as right as the calibration. Pixel coordinates are OpenCV's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from calibration import Calibration, project

from .flymodel import PosedPart

__all__ = ["Optics", "Renderer"]


@dataclass(frozen=True)
class Optics:
    """Image-formation settings.

    Attributes
    ----------
    supersample : int
        Sub-pixels per pixel along each axis for anti-aliasing.
    background, background_sd : float
        Mean background level at the image centre (DN) and its spread between cameras.
    vignetting : float
        Relative fall-off of the background at the image corners.
    gradient : float
        Relative amplitude of a random linear background gradient across the image.
    body_transmission, pin_transmission, wing_transmission : float
        Fraction of the backlight each part lets through (0 opaque, 1 invisible).
    read_noise : float
        Standard deviation of the sensor read noise (DN).
    shot_noise : float
        Shot-noise variance per DN of signal.
    exposure_us : float
        Exposure time (µs); 0 means no motion blur.
    blur_samples : int
        Instants rendered within the exposure.
    flicker, flicker_hz : float
        Lamp flicker: the light varies as ``1 + flicker · sin(2π flicker_hz t)`` (relative
        amplitude; 0 = steady light) plus a random part of half that SD per frame.
    """

    supersample: int = 4
    background: float = 205.0
    background_sd: float = 12.0
    vignetting: float = 0.25
    gradient: float = 0.05
    body_transmission: float = 0.12
    pin_transmission: float = 0.08
    wing_transmission: float = 0.55
    read_noise: float = 1.2
    shot_noise: float = 0.02
    exposure_us: float = 20.0
    blur_samples: int = 3
    flicker: float = 0.0
    flicker_hz: float = 100.0

    def transmission(self, part: str) -> float:
        if part == "pin":
            return self.pin_transmission
        if part in ("left", "right"):
            return self.wing_transmission
        return self.body_transmission

    def sample_offsets(self) -> np.ndarray:
        """Times (s) of the blur samples relative to the frame time (exposure centre)."""
        n = max(int(self.blur_samples), 1)
        if self.exposure_us <= 0 or n == 1:
            return np.zeros(1)
        return ((np.arange(n) + 0.5) / n - 0.5) * self.exposure_us * 1e-6

    def to_dict(self) -> dict:
        return asdict(self)

    def light(self, t_s: float, rng: np.random.Generator) -> float:
        """Relative brightness of the lamp at time ``t_s`` (s)."""
        if self.flicker <= 0:
            return 1.0
        return float(1 + self.flicker * (math.sin(2 * math.pi * self.flicker_hz * t_s)
                                         + 0.5 * rng.standard_normal()))


def _fill_convex(mask: np.ndarray, hull: np.ndarray) -> None:
    """Set the sub-pixels of ``mask`` whose centres lie inside a convex polygon.

    ``hull`` is the polygon in canvas coordinates (sub-pixel centres at integers). A sub-pixel
    is inside when its centre is, with half-open spans along each row, so that the filled area
    is an unbiased estimate of the polygon's area (OpenCV's polygon fill also paints the
    boundary, which would inflate every silhouette by half a sub-pixel).
    """
    a = hull
    b = np.roll(hull, -1, axis=0)
    rows = np.arange(mask.shape[0], dtype=float)[:, None]
    dy = b[:, 1] - a[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = a[:, 0] + (rows - a[:, 1]) * (b[:, 0] - a[:, 0]) / dy
    lo_y, hi_y = np.minimum(a[:, 1], b[:, 1]), np.maximum(a[:, 1], b[:, 1])
    spans = (rows >= lo_y) & (rows <= hi_y) & (dy != 0)
    xl = np.where(spans, x, np.inf).min(axis=1)
    xr = np.where(spans, x, -np.inf).max(axis=1)
    cols = np.arange(mask.shape[1], dtype=float)
    mask |= (cols >= xl[:, None]) & (cols < xr[:, None])


def _coverage(pieces: Sequence[np.ndarray], shape, ss: int):
    """Anti-aliased coverage of the union of projected convex pieces, on its bounding box.

    Parameters
    ----------
    pieces : sequence of numpy.ndarray, each (n, 2)
        Projected vertices (OpenCV pixels) of each convex piece.

    Returns
    -------
    (row0, col0, coverage) or None when nothing falls in the image.
    """
    h, w = shape
    pieces = [p[np.all(np.isfinite(p), axis=1)] for p in pieces]
    pieces = [p for p in pieces if len(p) >= 3]
    if not pieces:
        return None
    allv = np.concatenate(pieces)
    c0 = max(int(np.floor(allv[:, 0].min())) - 1, 0)
    r0 = max(int(np.floor(allv[:, 1].min())) - 1, 0)
    c1 = min(int(np.ceil(allv[:, 0].max())) + 2, w)
    r1 = min(int(np.ceil(allv[:, 1].max())) + 2, h)
    if c1 <= c0 or r1 <= r0:
        return None
    mask = np.zeros(((r1 - r0) * ss, (c1 - c0) * ss), bool)
    for p in pieces:
        # sub-pixel k of pixel c has its centre at c0 - 0.5 + (k + 0.5) / ss
        xy = ((p - [c0, r0] + 0.5) * ss - 0.5).astype(np.float32)
        hull = cv2.convexHull(xy)[:, 0, :].astype(float)
        if len(hull) >= 3:
            _fill_convex(mask, hull)
    cov = mask.reshape(r1 - r0, ss, c1 - c0, ss).mean(axis=(1, 3))
    return r0, c0, cov


class Renderer:
    """Renders posed parts through every camera of a calibration.

    Parameters
    ----------
    calibration : Calibration
        Cameras with image sizes (OpenCV pixels).
    optics : Optics
    seed : int
        Seeds the background of each camera and the sensor noise.
    backgrounds : sequence of numpy.ndarray, optional
        One background per camera, shape (height, width) in DN (e.g. real images of a rig);
        by default smooth synthetic ones (vignetting, a gradient) from ``optics``.
    """

    def __init__(self, calibration: Calibration, optics: Optics | None = None, seed: int = 0,
                 backgrounds: Sequence[np.ndarray] | None = None):
        for cam in calibration.cameras:
            if cam.width is None or cam.height is None:
                raise ValueError(f"camera {cam.name!r}: the renderer needs its image size")
        self.calibration = calibration
        self.optics = optics or Optics()
        self.rng = np.random.default_rng(seed)
        if backgrounds is None:
            self.backgrounds = [self._background(c.width, c.height)
                                for c in calibration.cameras]
        else:
            self.backgrounds = [np.asarray(b, np.float32) for b in backgrounds]
            for b, c in zip(self.backgrounds, calibration.cameras, strict=True):
                if b.shape != (c.height, c.width):
                    raise ValueError(f"camera {c.name!r}: background of {b.shape[1]}×"
                                     f"{b.shape[0]} px for an image of {c.width}×{c.height}")

    def _background(self, w: int, h: int) -> np.ndarray:
        o = self.optics
        level = o.background + o.background_sd * self.rng.standard_normal()
        v, u = np.mgrid[0:h, 0:w].astype(np.float32)
        du, dv = (u - (w - 1) / 2) / (w / 2), (v - (h - 1) / 2) / (h / 2)
        g = self.rng.standard_normal(2) * o.gradient
        b = level * (1 - o.vignetting * (du**2 + dv**2) / 2) * (1 + g[0] * du + g[1] * dv)
        return b.astype(np.float32)

    def transmission(self, samples: Sequence[Mapping[str, PosedPart]]) -> list[np.ndarray]:
        """Exposure-averaged transmission per camera (float32 images, 1 = background)."""
        out = []
        ss = self.optics.supersample
        for cam in self.calibration.cameras:
            total = np.zeros((cam.height, cam.width), np.float32)
            for parts in samples:
                t = np.ones((cam.height, cam.width), np.float32)
                for name, part in parts.items():
                    cov = _coverage([project(cam.dlt, v) for v in part.pieces], t.shape, ss)
                    if cov is None:
                        continue
                    r0, c0, a = cov
                    view = t[r0 : r0 + a.shape[0], c0 : c0 + a.shape[1]]
                    view *= (1 - a * (1 - self.optics.transmission(name))).astype(np.float32)
                total += t
            out.append(total / len(samples))
        return out

    def render(self, samples: Sequence[Mapping[str, PosedPart]], *, noise: bool = True,
               light: float = 1.0, bits: int = 8):
        """Images, one per camera, of the parts posed at each exposure sample.

        ``light`` scales the backlight (lamp flicker, :meth:`Optics.light`). ``bits``: the
        sensor's bit depth; 8 gives ``uint8`` images in DN, more gives ``uint16`` ones whose
        full scale is 2**bits − 1 (the same picture and noise, each DN × (2**bits − 1) / 255,
        rounded to whole values: a 12-bit camera's view of the same scene).
        """
        if not 8 <= bits <= 16:
            raise ValueError(f"bit depth {bits}: 8 to 16 bits")
        scale = np.float32(((1 << bits) - 1) / 255.0)
        top, dtype = (1 << bits) - 1, (np.uint8 if bits == 8 else np.uint16)
        images = []
        o = self.optics
        for bg, t in zip(self.backgrounds, self.transmission(samples), strict=True):
            img = (np.float32(light) * bg) * t
            if noise:
                sd = np.sqrt(o.read_noise**2 + o.shot_noise * np.maximum(img, 0))
                img = img + sd * self.rng.standard_normal(img.shape, dtype=np.float32)
            if bits != 8:
                img = img * scale
            images.append(np.clip(np.rint(img), 0, top).astype(dtype))
        return images
