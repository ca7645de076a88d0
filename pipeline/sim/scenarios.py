"""Named flight scenarios and the exact 12-DOF state of a simulated fly at any time.

A scenario fixes the perturbation (a target maximum pitch deflection, reached by adjusting the
pulse magnitude), the controller limits and the attitude in the lab. Pitch, forward and
vertical motion come from the closed-loop planar dynamics (:mod:`pipeline.sim.dynamics`); the
``yaw-roll`` scenario then turns the whole flight about the vertical and adds a prescribed roll
(a kinematic attitude, not part of the dynamics) so that reconstruction meets the general case.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from hullrec.angles import body_angles, body_rotation

from ..tables import kinematics_table
from .dynamics import Controller, FlightConfig, FlightResult, Pulse, simulate
from .flymodel import FlyState

__all__ = [
    "SCENARIOS",
    "FlightStates",
    "Scenario",
    "flight_kinematics",
    "flight_states",
    "max_deflection",
    "pulse_for_deflection",
]


@dataclass(frozen=True)
class Scenario:
    """A named kind of movie.

    Attributes
    ----------
    deflection_deg : float or None
        Target maximum pitch deflection after the pulse (None: no pulse).
    limit_deg : float or None
        Controller saturation ``|Δφ_front| ≤ limit``.
    yaw_deg, yaw_rate_deg_s : float
        Heading of the flight in the lab and a slow prescribed turn.
    roll_deg, roll_amp_deg, roll_freq_hz : float
        Prescribed roll: ``roll_deg + roll_amp_deg sin(2π f t)``.
    pre_ms : float
        Movie time before the pulse onset.
    frames : int
    mm_per_px : float
        Image scale of the rig (the large perturbation needs a wider field: the fly falls
        and drifts by more than 15 mm while it recovers).
        Default movie length.
    """

    name: str
    description: str
    deflection_deg: float | None = None
    limit_deg: float | None = None
    yaw_deg: float = 0.0
    yaw_rate_deg_s: float = 0.0
    roll_deg: float = 0.0
    roll_amp_deg: float = 0.0
    roll_freq_hz: float = 20.0
    pre_ms: float = 5.0
    frames: int = 400
    mm_per_px: float = 0.04


SCENARIOS = {
    s.name: s
    for s in (
        Scenario("hover", "unperturbed steady flight at 45° pitch", None, frames=300),
        Scenario("pitch-up", "5 ms pulse pitching the fly up by ≈ 25° (the paper's Fig. 1)",
                 25.0),
        Scenario("pitch-down", "5 ms pulse pitching the fly down by ≈ 23° (Fig. 2e-h)", -23.0),
        Scenario("large-pitch-down", "≈ -150° deflection corrected with |Δφ_front| ≤ 30°",
                 -150.0, limit_deg=30.0, frames=480, mm_per_px=0.05),
        Scenario("yaw-roll", "pitch-up ≈ 20° while yawed, turning and rolled (general case)",
                 20.0, yaw_deg=125.0, yaw_rate_deg_s=400.0, roll_deg=25.0, roll_amp_deg=10.0),
    )
}


def max_deflection(result: FlightResult, window_ms: float = 60.0) -> float:
    """Signed largest pitch deviation (deg) from the reference after the onset (NaN if the
    flight ends before it)."""
    t = result.t * 1e3
    d = result.pitch_deviation_deg()
    sel = (t >= 0) & (t <= window_ms)
    if not sel.any():
        return float("nan")
    i = np.argmax(np.abs(d[sel]))
    return float(d[sel][i])


def pulse_for_deflection(config: FlightConfig, target_deg: float, *, tol_deg: float = 0.3,
                         window_ms: float = 60.0) -> tuple[float, FlightResult]:
    """Pulse magnitude (rad/s²) whose maximum deflection is ``target_deg`` (secant search).

    Returns the magnitude and the flight simulated with it (up to ``config.end_ms``, and at
    least over the search window).
    """
    short = replace(config, end_ms=window_ms)

    def deflection(accel):
        r = simulate(replace(short, pulse=replace(config.pulse, accel_rad_s2=accel)))
        return max_deflection(r, window_ms), r

    # the lab's simulation: ≈ 7e3 rad/s² for 5 ms gives ≈ 25°; deflection ∝ magnitude at first
    a0 = 7e3 * target_deg / 25.0 * 5.0 / config.pulse.duration_ms
    d0, _ = deflection(a0)
    a1 = a0 * target_deg / d0
    d1, _ = deflection(a1)
    for _ in range(12):
        if abs(d1 - target_deg) <= tol_deg:
            break
        a0, d0, a1 = a1, d1, a1 + (target_deg - d1) * (a1 - a0) / (d1 - d0)
        d1, _ = deflection(a1)
    else:
        raise ValueError(f"no pulse found giving a {target_deg}° deflection (got {d1:.1f}°)")
    result = simulate(replace(config, pulse=replace(config.pulse, accel_rad_s2=a1),
                              end_ms=max(config.end_ms, window_ms)))
    return a1, result


@dataclass(frozen=True, eq=False)
class FlightStates:
    """The 12-DOF state at a set of times (mm and radians).

    Attributes
    ----------
    t : numpy.ndarray, shape (n,)
        Time (s) from the pulse onset.
    position : numpy.ndarray, shape (n, 3)
        Body centroid, lab frame (mm).
    body : numpy.ndarray, shape (n, 3)
        Yaw, pitch, roll.
    left, right : numpy.ndarray, shape (n, 3)
        Stroke, deviation, wing pitch.
    """

    t: np.ndarray
    position: np.ndarray
    body: np.ndarray
    left: np.ndarray
    right: np.ndarray

    def state(self, i: int) -> FlyState:
        return FlyState(self.position[i], *self.body[i], tuple(self.left[i]),
                        tuple(self.right[i]))


def flight_states(result: FlightResult, t: np.ndarray, scenario: Scenario,
                  origin_mm: np.ndarray) -> FlightStates:
    """States of the simulated fly at times ``t`` (s), placed in the lab.

    The planar flight (x forward, z up) is turned by the scenario's heading about the vertical
    and translated by ``origin_mm``; the body centroid is the centre of mass minus the
    morphology's ``com_offset`` (the pin's shift), rotated with the body.
    """
    t = np.asarray(t, dtype=float)
    m = result.config.morphology
    pitch = np.interp(t, result.t, result.pitch)
    yaw = math.radians(scenario.yaw_deg) + math.radians(scenario.yaw_rate_deg_s) * t
    roll = math.radians(scenario.roll_deg) + math.radians(scenario.roll_amp_deg) * np.sin(
        2 * math.pi * scenario.roll_freq_hz * t)
    cx = np.interp(t, result.t, result.x) * 1e3
    cz = np.interp(t, result.t, result.z) * 1e3
    h = math.radians(scenario.yaw_deg)
    com = np.column_stack([cx * math.cos(h), cx * math.sin(h), cz]) + origin_mm
    r = body_rotation(yaw, pitch, roll)
    centroid = com - r @ np.asarray(m.com_offset_mm)
    phi, theta, eta = result.wing_angles(t)
    wing = np.column_stack([phi, theta, eta])
    return FlightStates(t=t, position=centroid, body=np.column_stack([yaw, pitch, roll]),
                        left=wing, right=wing.copy())


def flight_config(scenario: Scenario, *, fps: float, frames: int, controller: Controller,
                  pulse_ms: float = 5.0, settle_ms: float = 30.0, **kwargs) -> FlightConfig:
    """The dynamics configuration of a scenario's movie (before the pulse magnitude)."""
    pre = round(scenario.pre_ms * 1e-3 * fps) / fps * 1e3
    end = max((frames - 1) / fps * 1e3 - pre, 0.0)
    ctrl = replace(controller, limit_deg=scenario.limit_deg
                   if scenario.limit_deg is not None else controller.limit_deg)
    return FlightConfig(controller=ctrl, settle_controller=replace(ctrl, limit_deg=None),
                        pulse=Pulse(0.0, 0.0, pulse_ms), settle_ms=pre + settle_ms,
                        end_ms=end, fps=fps, **kwargs)


def flight_kinematics(controller: Controller, accel: float, *, fps: float = 8000.0,
                      frames: int = 440, pre_ms: float = 10.0, phase_deg: float = 0.0):
    """Exact kinematics table of a simulated pitch perturbation, without rendering a movie.

    The ``pitch-up`` scenario's flight with a given pulse (rad/s², starting at the onset)
    and wingbeat phase at the onset (deg), as ``kinematics.csv`` columns plus
    ``body_pitch_continuous_deg``.

    Returns
    -------
    table : pandas.DataFrame
    onset : int
        The onset frame.
    """
    sc = replace(SCENARIOS["pitch-up"], pre_ms=pre_ms)
    cfg = flight_config(sc, fps=fps, frames=frames, controller=controller)
    cfg = replace(cfg, stroke=replace(cfg.stroke, phase_deg=phase_deg),
                  pulse=replace(cfg.pulse, accel_rad_s2=accel))
    r = simulate(cfg)
    onset = round(pre_ms * 1e-3 * fps)
    idx = np.arange(frames)
    st = flight_states(r, (idx - onset) / fps, sc, np.zeros(3))
    body = np.column_stack(body_angles(body_rotation(*st.body.T)))
    table = kinematics_table(idx, fps, onset, st.position, body, st.left, st.right,
                             {"body_pitch_continuous_deg": np.degrees(st.body[:, 1])})
    return table, onset
