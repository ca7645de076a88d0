"""Body and wing Euler angles, forward and inverse (docs/conventions.md, normative).

All functions take and return radians and unit vectors in lab coordinates (z up), and broadcast
over leading dimensions: a rotation is ``(..., 3, 3)``, a vector ``(..., 3)``, an angle
``(...)``. Conversion to degrees happens only when files are written.

Body: ``R_body = Rz(yaw) · Ry(-pitch) · Rx(roll)``, columns ``x_b`` (tail to head), ``y_b``
(toward the fly's left), ``z_b`` (dorsal). Stroke plane: ``R_sp = R_body · Ry(beta)``, columns
``f`` (anterior), ``y_b``, ``n`` (normal, dorsal). Left wing in stroke-plane coordinates::

    s   = ( cos θ cos φ,   cos θ sin φ,   sin θ )
    e_t = ( -sin φ,        cos φ,         0     )
    e_n = ( -sin θ cos φ, -sin θ sin φ,   cos θ )
    c   = -cos η · e_t + sin η · e_n

The right wing is the mirror image through the sagittal plane (its ``y_b`` component negated).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "SIDES",
    "body_angles",
    "body_rotation",
    "cross",
    "rot_x",
    "rot_y",
    "rot_z",
    "stroke_plane_rotation",
    "wing_angles",
    "wing_vectors",
]

#: Wing sides; the sign is that of the wing's ``y_b`` component (left is +y_b).
SIDES = {"left": 1.0, "right": -1.0}


def cross(a, b) -> np.ndarray:
    """Cross product of vectors ``(..., 3)`` over the last axis, broadcast.

    Several times faster than ``np.cross`` on small arrays (it matters in the wing fit's and
    the simulator's inner loops), and the same to the bit: each component is
    ``a_i b_j - a_j b_i``, as numpy computes it.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _rot(angle, i, j):
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    r = np.zeros((*a.shape, 3, 3))
    k = 3 - i - j
    r[..., k, k] = 1.0
    r[..., i, i] = c
    r[..., j, j] = c
    r[..., i, j] = -s
    r[..., j, i] = s
    return r


def rot_x(angle) -> np.ndarray:
    """Right-handed rotation about x, shape (..., 3, 3)."""
    return _rot(angle, 1, 2)


def rot_y(angle) -> np.ndarray:
    """Right-handed rotation about y, shape (..., 3, 3)."""
    return _rot(angle, 2, 0)


def rot_z(angle) -> np.ndarray:
    """Right-handed rotation about z, shape (..., 3, 3)."""
    return _rot(angle, 0, 1)


def body_rotation(yaw, pitch, roll) -> np.ndarray:
    """``R_body = Rz(yaw) · Ry(-pitch) · Rx(roll)`` (radians); columns ``x_b, y_b, z_b``."""
    return rot_z(yaw) @ rot_y(-np.asarray(pitch, dtype=float)) @ rot_x(roll)


def body_angles(rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Yaw, pitch, roll (radians) of body rotation(s) ``(..., 3, 3)``.

    ``pitch = asin(x_b · z)``, ``yaw = atan2(x_b · y, x_b · x)`` in (-π, π], and roll from
    ``y_b`` after undoing yaw and pitch. Exact inverse of :func:`body_rotation` for
    ``|pitch| < 90°``; at ±90° pitch yaw is undefined and the whole heading goes into roll.
    """
    r = np.asarray(rotation, dtype=float)
    xb, yb = r[..., :, 0], r[..., :, 1]
    pitch = np.arcsin(np.clip(xb[..., 2], -1.0, 1.0))
    yaw = np.arctan2(xb[..., 1], xb[..., 0])
    undo = rot_y(pitch) @ rot_z(-yaw)
    y1 = np.einsum("...ij,...j->...i", undo, yb)
    roll = np.arctan2(y1[..., 2], y1[..., 1])
    return yaw, pitch, roll


def stroke_plane_rotation(body: np.ndarray, beta: float) -> np.ndarray:
    """``R_sp = R_body · Ry(beta)``: columns ``f`` (anterior), ``y_b``, ``n`` (dorsal normal)."""
    return np.asarray(body, dtype=float) @ rot_y(beta)


def wing_vectors(phi, theta, eta, stroke_plane: np.ndarray, side: str = "left"):
    """Span and chord unit vectors of a wing in lab coordinates.

    Parameters
    ----------
    phi, theta, eta : array_like, shape (...)
        Stroke, deviation and wing pitch (radians).
    stroke_plane : numpy.ndarray, shape (..., 3, 3)
        ``R_sp`` from :func:`stroke_plane_rotation`.
    side : {"left", "right"}

    Returns
    -------
    span, chord : numpy.ndarray, shape (..., 3)
        ``s`` (hinge to tip) and ``c`` (trailing edge to leading edge).
    """
    phi, theta, eta = (np.asarray(a, dtype=float) for a in (phi, theta, eta))
    cp, sp, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    s = np.stack([ct * cp, ct * sp, st], axis=-1)
    e_t = np.stack([-sp, cp, np.zeros_like(sp)], axis=-1)
    e_n = np.stack([-st * cp, -st * sp, ct], axis=-1)
    c = -np.cos(eta)[..., None] * e_t + np.sin(eta)[..., None] * e_n
    mirror = np.array([1.0, SIDES[side], 1.0])
    r = np.asarray(stroke_plane, dtype=float)
    span = np.einsum("...ij,...j->...i", r, s * mirror)
    chord = np.einsum("...ij,...j->...i", r, c * mirror)
    return span, chord


def wing_angles(span, chord, stroke_plane: np.ndarray, side: str = "left"):
    """Stroke, deviation and wing pitch (radians) from span and chord vectors (lab frame).

    Inverse of :func:`wing_vectors`: ``φ = atan2(s·y_b, s·f)``, ``θ = asin(s·n)``,
    ``η = atan2(c·e_n, -c·e_t)``, after mirroring a right wing. ``chord`` need not be exactly
    perpendicular to ``span``: only its component normal to the span counts.

    Returns
    -------
    phi, theta, eta : numpy.ndarray, shape (...)
    """
    r = np.asarray(stroke_plane, dtype=float)
    mirror = np.array([1.0, SIDES[side], 1.0])
    s = np.einsum("...ji,...j->...i", r, np.asarray(span, dtype=float)) * mirror
    c = np.einsum("...ji,...j->...i", r, np.asarray(chord, dtype=float)) * mirror
    s = s / np.linalg.norm(s, axis=-1, keepdims=True)
    phi = np.arctan2(s[..., 1], s[..., 0])
    theta = np.arcsin(np.clip(s[..., 2], -1.0, 1.0))
    cp, sp, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    e_t = np.stack([-sp, cp, np.zeros_like(sp)], axis=-1)
    e_n = np.stack([-st * cp, -st * sp, ct], axis=-1)
    eta = np.arctan2(np.sum(c * e_n, axis=-1), -np.sum(c * e_t, axis=-1))
    return phi, theta, eta
