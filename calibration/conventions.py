"""Pixel conventions and their exact conversion (docs/conventions.md, "Pixels").

Internally every image coordinate is OpenCV's: ``(u, v) = (column, row)``, with the origin at
the centre of the top-left pixel and ``v`` growing downward. Other tools count pixels from 1,
or measure ``v`` upward from the bottom of the image. Each convention is an affine map of
OpenCV coordinates, ``u' = a_u u + b_u`` and ``v' = a_v v + b_v``, so converting DLT
coefficients between conventions is exact (a linear recombination of the 11 coefficients).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import CalibrationError

__all__ = [
    "OPENCV",
    "PixelConvention",
    "convert_dlt",
    "convert_points",
]

_ORIGINS = ("top-left", "bottom-left")


@dataclass(frozen=True)
class PixelConvention:
    """Where pixel coordinates start and which way ``v`` grows.

    Parameters
    ----------
    origin : {"top-left", "bottom-left"}
        ``top-left``: ``v`` grows downward (OpenCV, flydra, DLTdv8). ``bottom-left``: ``v`` grows
        upward from the bottom row (DLTdv7 and earlier, easyWand, Argus).
    first_pixel : {0, 1}
        Coordinate of the centre of the first pixel.
    """

    origin: str = "top-left"
    first_pixel: int = 0

    def __post_init__(self) -> None:
        if self.origin not in _ORIGINS:
            raise CalibrationError(
                f"pixel_origin must be one of {', '.join(_ORIGINS)}, not {self.origin!r}"
            )
        if self.first_pixel not in (0, 1):
            raise CalibrationError(f"first_pixel must be 0 or 1, not {self.first_pixel!r}")

    def affine(self, height: float | None) -> tuple[float, float, float, float]:
        """Coefficients ``(a_u, b_u, a_v, b_v)`` of the map from OpenCV pixels to this convention.

        Parameters
        ----------
        height : float or None
            Image height in pixels; required for ``bottom-left``.
        """
        b = float(self.first_pixel)
        if self.origin == "top-left":
            return 1.0, b, 1.0, b
        if height is None:
            raise CalibrationError(
                "the image height is needed to convert a bottom-left pixel convention "
                "(give the image size)"
            )
        # OpenCV row r -> H - r (first_pixel 1) or H - 1 - r (first_pixel 0).
        return 1.0, b, -1.0, float(height) - 1.0 + b


OPENCV = PixelConvention("top-left", 0)


def _map(src: PixelConvention, dst: PixelConvention, height: float | None):
    """Affine map ``(a_u, b_u, a_v, b_v)`` taking ``src`` coordinates to ``dst`` coordinates."""
    sa_u, sb_u, sa_v, sb_v = src.affine(height)
    da_u, db_u, da_v, db_v = dst.affine(height)
    # src = sa * cv + sb  ->  cv = (src - sb) / sa  ->  dst = da * cv + db
    a_u, a_v = da_u / sa_u, da_v / sa_v
    return a_u, db_u - a_u * sb_u, a_v, db_v - a_v * sb_v


def convert_points(
    uv: np.ndarray,
    src: PixelConvention,
    dst: PixelConvention,
    height: float | None = None,
) -> np.ndarray:
    """Convert image coordinates between pixel conventions.

    Parameters
    ----------
    uv : array_like, shape (..., 2)
        Image coordinates ``(u, v)`` in pixels, in convention ``src``. NaN stays NaN.
    src, dst : PixelConvention
        Conventions of the input and of the output.
    height : float, optional
        Image height in pixels, needed when either convention is ``bottom-left``.

    Returns
    -------
    numpy.ndarray, shape (..., 2)
        The same points in convention ``dst``.
    """
    uv = np.asarray(uv, dtype=float)
    if src == dst:
        return uv.copy()
    a_u, b_u, a_v, b_v = _map(src, dst, height)
    out = np.empty_like(uv)
    out[..., 0] = a_u * uv[..., 0] + b_u
    out[..., 1] = a_v * uv[..., 1] + b_v
    return out


def convert_dlt(
    dlt: np.ndarray,
    src: PixelConvention,
    dst: PixelConvention,
    height: float | None = None,
) -> np.ndarray:
    """Convert 11 DLT coefficients so that they project into another pixel convention.

    With ``u' = a u + b``, the new numerator is ``a (L1 x + L2 y + L3 z + L4) + b (L9 x + L10 y +
    L11 z + 1)``, so the denominator (L9..L11) is unchanged and the conversion is exact.

    Parameters
    ----------
    dlt : array_like, shape (11,) or (n, 11)
        DLT coefficients that project into convention ``src``.
    src, dst : PixelConvention
    height : float, optional
        Image height in pixels, needed when either convention is ``bottom-left``.

    Returns
    -------
    numpy.ndarray, same shape as ``dlt``
    """
    dlt = np.asarray(dlt, dtype=float)
    if src == dst:
        return dlt.copy()
    a_u, b_u, a_v, b_v = _map(src, dst, height)
    den = np.concatenate([dlt[..., 8:11], np.ones((*dlt.shape[:-1], 1))], axis=-1)
    out = dlt.copy()
    out[..., 0:4] = a_u * dlt[..., 0:4] + b_u * den
    out[..., 4:8] = a_v * dlt[..., 4:8] + b_v * den
    return out
