"""Quasi-steady aerodynamic torque from measured 12-DOF kinematics (the simulator's model).

Per frame, each wing's span and chord come from its angles (docs/conventions.md), the wing tip's
velocity from the time derivative of its position (body translation, body rotation and wing
motion together), and :func:`pipeline.aero.wing_load` gives force and torque about the
centre of mass; the sum of both wings is expressed about the body axes.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from hullrec.angles import body_rotation, stroke_plane_rotation, wing_vectors
from hullrec.morphology import Morphology

from ..aero import body_axes_torque, wing_load

__all__ = ["quasi_steady_torque"]


def quasi_steady_torque(table: pd.DataFrame, fps: float,
                        morphology: Morphology | None = None) -> np.ndarray:
    """Roll, pitch and yaw torque (N·m) about the body axes, per frame.

    Parameters
    ----------
    table : pandas.DataFrame
        A kinematics table (docs/conventions.md columns; mm and degrees).
    fps : float
    morphology : Morphology, optional
        Wing size, hinges and centre of mass relative to the body centroid.

    Returns
    -------
    numpy.ndarray, shape (n, 3)
        ``(roll, pitch, yaw)``, pitch positive nose up; NaN where a quantity is missing.
    """
    m = morphology or Morphology()
    rad = np.radians
    r_body = body_rotation(rad(table["body_yaw_deg"].to_numpy()),
                           rad(table["body_pitch_deg"].to_numpy()),
                           rad(table["body_roll_deg"].to_numpy()))
    r_sp = stroke_plane_rotation(r_body, m.beta)
    pos = table[["x_mm", "y_mm", "z_mm"]].to_numpy() * 1e-3
    com = pos + np.einsum("nij,j->ni", r_body, np.asarray(m.com_offset_mm) * 1e-3)
    dt = 1.0 / fps
    total = np.zeros((len(table), 3))
    for side in ("left", "right"):
        s, c = wing_vectors(rad(table[f"{side}_stroke_deg"].to_numpy()),
                            rad(table[f"{side}_deviation_deg"].to_numpy()),
                            rad(table[f"{side}_pitch_deg"].to_numpy()), r_sp, side)
        h = np.einsum("nij,j->ni", r_body, m.hinge_body_mm(side) * 1e-3)
        tip = com + h + m.wing_span_mm * 1e-3 * s
        u_tip = np.gradient(tip, dt, axis=0)
        total += wing_load(s, c, h, u_tip, m).torque
    return body_axes_torque(total, r_body)
