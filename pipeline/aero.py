"""Quasi-steady translational aerodynamics of flapping wings (the paper's Eq. 1-2;
docs/reference.md, "Quasi-steady aerodynamics").

One model, shared by the simulator and by the analysis of measured kinematics::

    F_L = ½ ρ S U_t² r̂₂² C_L(α),   F_D = ½ ρ S U_t² r̂₂² C_D(α)

with the Robofly coefficients ``C_L = 0.225 + 1.58 sin(2.13 α − 7.20°)`` and
``C_D = 1.92 − 1.55 cos(2.04 α − 9.82°)`` (α in degrees, Sane & Dickinson 2001). ``U_t`` is the
wing-tip velocity (wing motion + body translation + body rotation), drag is anti-parallel to
it, lift perpendicular to drag and to the span, on the side of the chord's leading edge
(negative ``C_L`` past 90° turns it round), and α is the angle between the chord and ``U_t``.
The force acts at the chord centre, 70 % of the span from the hinge.

Everything here is SI (m, m/s, N, N·m) and vectorised over leading dimensions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hullrec.angles import body_rotation, cross, stroke_plane_rotation, wing_vectors
from hullrec.morphology import Morphology

__all__ = [
    "WingLoad",
    "body_axes_torque",
    "force_coefficients",
    "still_body_pitch_torque",
    "wing_load",
]


def force_coefficients(alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lift and drag coefficients at angle of attack ``alpha`` (radians, 0..π).

    Checks (docs/reference.md): ``C_L`` peaks at ≈ 1.805 near 45.6°, ``C_D(0) ≈ 0.393``,
    ``C_D(90°) ≈ 3.461``.
    """
    a = np.degrees(np.asarray(alpha, dtype=float))
    cl = 0.225 + 1.58 * np.sin(np.radians(2.13 * a - 7.20))
    cd = 1.92 - 1.55 * np.cos(np.radians(2.04 * a - 9.82))
    return cl, cd


@dataclass(frozen=True, eq=False)
class WingLoad:
    """Aerodynamic load of one wing.

    Attributes
    ----------
    force : numpy.ndarray, shape (..., 3)
        Lift + drag (N), lab frame.
    torque : numpy.ndarray, shape (..., 3)
        About the centre of mass (N·m), lab frame.
    alpha : numpy.ndarray, shape (...)
        Angle of attack (radians).
    """

    force: np.ndarray
    torque: np.ndarray
    alpha: np.ndarray


def _unit(v):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, v / n, 0.0), n[..., 0]


def wing_load(
    span: np.ndarray,
    chord: np.ndarray,
    hinge: np.ndarray,
    tip_velocity: np.ndarray,
    morphology: Morphology,
) -> WingLoad:
    """Quasi-steady force and torque of one wing.

    Parameters
    ----------
    span, chord : array_like, shape (..., 3)
        Unit span (hinge to tip) and chord (trailing to leading edge) vectors, lab frame.
    hinge : array_like, shape (..., 3)
        Hinge position relative to the centre of mass (m), lab frame.
    tip_velocity : array_like, shape (..., 3)
        Velocity of the wing tip relative to still air (m/s), lab frame.
    morphology : Morphology

    Returns
    -------
    WingLoad
    """
    s = np.asarray(span, dtype=float)
    c = np.asarray(chord, dtype=float)
    u_hat, speed = _unit(np.asarray(tip_velocity, dtype=float))
    alpha = np.arccos(np.clip(np.sum(c * u_hat, axis=-1), -1.0, 1.0))
    cl, cd = force_coefficients(alpha)
    q = (0.5 * morphology.air_density * morphology.wing_area_mm2 * 1e-6
         * morphology.r2_squared * speed**2)
    lift_dir, _ = _unit(cross(u_hat, s))
    lift_dir = lift_dir * np.where(np.sum(lift_dir * c, axis=-1) < 0, -1.0, 1.0)[..., None]
    force = (q * cl)[..., None] * lift_dir - (q * cd)[..., None] * u_hat
    r_span = morphology.cop_span_fraction * morphology.wing_span_mm * 1e-3
    arm = (np.asarray(hinge, dtype=float) + r_span * s
           + morphology.cop_chord_offset_mm * 1e-3 * c)
    return WingLoad(force=force, torque=cross(arm, force), alpha=alpha)


def body_axes_torque(torque: np.ndarray, body_rotation: np.ndarray) -> np.ndarray:
    """Roll, pitch and yaw torque about the body axes, signed as the body angles.

    Parameters
    ----------
    torque : array_like, shape (..., 3)
        Lab-frame torque (N·m).
    body_rotation : array_like, shape (..., 3, 3)
        ``R_body``, columns ``x_b, y_b, z_b``.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        ``(roll, pitch, yaw)``, signed like the body angles of docs/conventions.md: roll about
        ``x_b`` (positive lifts the left side), pitch about ``-y_b`` (positive nose up), yaw
        about ``z_b``.
    """
    t = np.asarray(torque, dtype=float)
    r = np.asarray(body_rotation, dtype=float)
    local = np.einsum("...ji,...j->...i", r, t)  # components on x_b, y_b, z_b
    return np.stack([local[..., 0], -local[..., 1], local[..., 2]], axis=-1)


def still_body_pitch_torque(t: np.ndarray, wings: dict, morphology: Morphology) -> np.ndarray:
    """Pitch torque of rigid flapping wings on a body held still in still air.

    The body frame is the lab frame (a body at rest feels the same torque about its own axes
    whatever its attitude); each wing turns about its hinge (``morphology.hinge_body_mm``,
    above and ahead of the centre of mass), its tip velocity is the time derivative of the
    span vector (second-order differences over ``t``), and :func:`wing_load` gives its force
    and torque about the centre of mass. This is the calculation behind the paper's Fig. 4.

    Parameters
    ----------
    t : array_like, shape (n,)
        Time (s), increasing; a fine grid (tens of samples per half-stroke) keeps the
        differentiation error small.
    wings : dict of str to tuple of array_like
        ``side`` (``"left"``, ``"right"``) → ``(stroke, deviation, wing_pitch)``, each of
        shape (n,), radians (docs/conventions.md, wing Euler angles).
    morphology : Morphology

    Returns
    -------
    numpy.ndarray, shape (n,)
        Pitch torque (N·m), + nose up, summed over the wings given.
    """
    t = np.asarray(t, dtype=float)
    r_body = body_rotation(0.0, 0.0, 0.0)
    r_sp = stroke_plane_rotation(r_body, morphology.beta)
    total = np.zeros((len(t), 3))
    for side, (phi, theta, eta) in wings.items():
        s, c = wing_vectors(phi, theta, eta, r_sp, side)
        u_tip = morphology.wing_span_mm * 1e-3 * np.gradient(s, t, axis=0, edge_order=2)
        hinge = np.broadcast_to(morphology.hinge_body_mm(side) * 1e-3, s.shape)
        total += wing_load(s, c, hinge, u_tip, morphology).torque
    return body_axes_torque(total, r_body)[..., 1]
