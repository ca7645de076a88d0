"""Planar flight dynamics of a fly under pitch control (the paper's "Numerical Simulation").

Newton-Euler equations for forward (x), vertical (z) and pitch motion of a rigid body driven by
two wings with the simplified kinematics of docs/conventions.md and the quasi-steady aerodynamics of
:mod:`pipeline.aero`; gravity along -z; an external pitch-torque pulse; the front stroke angle
as the only control input (φ0 and φm move together so that φ_back stays fixed)::

    Δφ_front(t) = K_p θ̇(t − ΔT) + K_i Δθ(t − ΔT)

either as a delay differential equation (continuous mode) or, as in the paper's supplement,
updated once per wingbeat from the means of θ and θ̇ over the previous wingbeat.

Integration: classical Runge-Kutta, fixed step (a divisor of the output frame interval), with
the control held over each step. Units: SI inside, degrees and milliseconds in the
configuration and in the outputs.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np
import scipy.optimize

from hullrec.angles import body_rotation, cross, stroke_plane_rotation, wing_vectors
from hullrec.morphology import Morphology

from ..aero import body_axes_torque, wing_load

__all__ = [
    "CONTROLLERS",
    "Controller",
    "FlightConfig",
    "FlightResult",
    "PitchForcing",
    "Pulse",
    "WingStroke",
    "cycle_mean_load",
    "mean_pitch_acceleration",
    "periodic_motion",
    "simulate",
    "simulate_tethered",
    "stroke_angles",
    "trim",
]

CONTROLLERS = ("pi", "p", "i", "none")

#: Physical bounds of the front stroke angle whatever the controller asks (deg): a wing cannot
#: sweep further forward than this, nor its front angle come within 20° of its back angle.
PHI_FRONT_MIN_DEG = -30.0
PHI_FRONT_GAP_DEG = 20.0


@dataclass(frozen=True)
class WingStroke:
    """Simplified wing kinematics (Chang & Wang 2014; docs/conventions.md), both wings alike.

    ``φ(t) = φ0 + φm asin(K sin ωt')/asin K``, ``η(t) = η0 + ηm tanh(C sin(ωt' + δη))/tanh C``,
    ``θ(t) = θ0 + θm cos(2ωt' + δθ)`` with ``ωt' = ωt + phase`` and ``φ0 ∓ φm`` the front and
    back stroke angles. Defaults: the lab's dynamical simulation (docs/reference.md).
    """

    phi_front_deg: float = 20.0
    phi_back_deg: float = 170.0
    stroke_k: float = 0.7
    eta0_deg: float = 90.0
    etam_deg: float = 53.0
    delta_eta_deg: float = 72.4
    eta_c: float = 2.4
    theta0_deg: float = 0.0
    thetam_deg: float = 0.0
    delta_theta_deg: float = 90.0
    freq_hz: float = 250.0
    phase_deg: float = 0.0

    @property
    def period(self) -> float:
        """Wingbeat period (s)."""
        return 1.0 / self.freq_hz


def stroke_angles(t, stroke: WingStroke, phi_front_deg=None, phi_front_rate=0.0):
    """Wing angles and their rates at times ``t``.

    Parameters
    ----------
    t : array_like
        Time (s).
    stroke : WingStroke
    phi_front_deg : array_like, optional
        Front stroke angle (deg) at ``t``; default ``stroke.phi_front_deg``.
    phi_front_rate : array_like
        Its time derivative (deg/s), which moves the wing too.

    Returns
    -------
    phi, theta, eta, phi_dot, theta_dot : numpy.ndarray
        Radians and radians per second.
    """
    t = np.asarray(t, dtype=float)
    pf = np.radians(stroke.phi_front_deg if phi_front_deg is None else phi_front_deg)
    pb = math.radians(stroke.phi_back_deg)
    pf_dot = np.radians(phi_front_rate)
    w = 2 * math.pi * stroke.freq_hz
    wt = w * t + math.radians(stroke.phase_deg)
    k = stroke.stroke_k
    ak = math.asin(k)
    g = np.arcsin(k * np.sin(wt)) / ak
    g_dot = k * w * np.cos(wt) / np.sqrt(1 - (k * np.sin(wt)) ** 2) / ak
    phi0, phim = (pf + pb) / 2, (pb - pf) / 2
    phi = phi0 + phim * g
    phi_dot = phim * g_dot + pf_dot * (1 - g) / 2
    c = stroke.eta_c
    eta = math.radians(stroke.eta0_deg) + math.radians(stroke.etam_deg) * np.tanh(
        c * np.sin(wt + math.radians(stroke.delta_eta_deg))) / math.tanh(c)
    th_arg = 2 * wt + math.radians(stroke.delta_theta_deg)
    theta = math.radians(stroke.theta0_deg) + math.radians(stroke.thetam_deg) * np.cos(th_arg)
    theta_dot = -2 * w * math.radians(stroke.thetam_deg) * np.sin(th_arg)
    return phi, theta, eta, phi_dot, theta_dot


@dataclass(frozen=True)
class Controller:
    """Pitch controller ``Δφ_front = K_p θ̇(t − ΔT) + K_i Δθ(t − ΔT)``.

    Attributes
    ----------
    kind : {"pi", "p", "i", "none"}
        Which terms act (the gains of the others are ignored).
    k_i : float
        Integral gain (deg of φ_front per deg of pitch). Paper: 0.3 ± 0.15.
    k_p_ms : float
        Proportional gain (ms: deg of φ_front per deg/ms of pitch rate). Paper: 7 ± 2.1 ms.
    delay_ms : float
        ΔT. Paper: 6 ± 1.7 ms. Unused in ``wingbeat`` mode (the delay is one wingbeat).
    mode : {"continuous", "wingbeat"}
    limit_deg : float or None
        Saturation ``|Δφ_front| ≤ limit``.
    """

    kind: str = "pi"
    k_i: float = 0.3
    k_p_ms: float = 7.0
    delay_ms: float = 6.0
    mode: str = "continuous"
    limit_deg: float | None = None

    def __post_init__(self):
        if self.kind not in CONTROLLERS:
            raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)}, not "
                             f"{self.kind!r}")
        if self.mode not in ("continuous", "wingbeat"):
            raise ValueError(f"controller mode must be continuous or wingbeat, not {self.mode!r}")
        if self.delay_ms < 0:
            raise ValueError("the controller delay must be >= 0")

    @property
    def gains(self) -> tuple[float, float]:
        """Effective ``(K_i, K_p in s)`` for this kind."""
        k_i = self.k_i if self.kind in ("pi", "i") else 0.0
        k_p = self.k_p_ms * 1e-3 if self.kind in ("pi", "p") else 0.0
        return k_i, k_p

    def output(self, dtheta_deg, rate_deg_s):
        """Δφ_front (deg) for pitch deviation (deg) and pitch rate (deg/s), saturated."""
        k_i, k_p = self.gains
        out = k_p * np.asarray(rate_deg_s) + k_i * np.asarray(dtheta_deg)
        if self.limit_deg is not None:
            out = np.clip(out, -self.limit_deg, self.limit_deg)
        return out


@dataclass(frozen=True)
class Pulse:
    """External pitch-torque pulse, given as the pitch acceleration it alone would cause.

    ``accel_rad_s2 > 0`` pitches the nose up. The lab's simulation: ≈ 7e3 rad/s² for 5 ms.
    """

    accel_rad_s2: float = 0.0
    start_ms: float = 0.0
    duration_ms: float = 5.0


@dataclass(frozen=True)
class FlightConfig:
    """Everything that defines one simulated flight.

    Attributes
    ----------
    controller : Controller
        Acts from t = 0 (the pulse onset).
    settle_controller : Controller
        Acts before t = 0 while the fly settles to steady flight (the paper: PI).
    pitch_ref_deg : float
        Reference body pitch (45°); the fly is trimmed there.
    settle_ms : float
        Simulated time before t = 0.
    end_ms : float
        Last time simulated.
    fps : float
        Output sampling rate (frames per second).
    substeps : int
        Integration steps per output frame.
    trim : bool
        Start in trimmed steady flight at the reference pitch (:func:`trim`): baseline
        φ_front and drift velocity; otherwise at rest with ``stroke.phi_front_deg``.
    """

    morphology: Morphology = field(default_factory=Morphology)
    stroke: WingStroke = field(default_factory=WingStroke)
    controller: Controller = field(default_factory=Controller)
    settle_controller: Controller = field(default_factory=Controller)
    pulse: Pulse = field(default_factory=Pulse)
    pitch_ref_deg: float = 45.0
    settle_ms: float = 100.0
    end_ms: float = 100.0
    fps: float = 8000.0
    substeps: int = 2
    trim: bool = True

    def to_dict(self) -> dict:
        return asdict(self)


def _wing_state(phi, theta_w, eta, phi_dot, theta_w_dot, r_sp, side):
    """Lab span and chord, and the span's rate of change relative to the body."""
    s, c = wing_vectors(phi, theta_w, eta, r_sp, side)
    cp, sp, ct, st = np.cos(phi), np.sin(phi), np.cos(theta_w), np.sin(theta_w)
    e_t = np.stack([-sp, cp, np.zeros_like(sp)], axis=-1)
    e_n = np.stack([-st * cp, -st * sp, ct], axis=-1)
    rate = (ct * phi_dot)[..., None] * e_t + np.asarray(theta_w_dot)[..., None] * e_n
    rate = rate * np.array([1.0, 1.0 if side == "left" else -1.0, 1.0])
    return s, c, np.einsum("...ij,...j->...i", r_sp, rate)


def aero_load(t, pitch, pitch_rate, velocity, stroke, morphology, phi_front_deg,
              phi_front_rate=0.0):
    """Total wing force (N) and body-axes torque (N·m) of a planar flyer (yaw = roll = 0).

    Parameters broadcast over leading dimensions: ``t`` (s), ``pitch`` (rad), ``pitch_rate``
    (rad/s), ``velocity`` (..., 3) of the centre of mass (m/s), ``phi_front_deg``.

    Returns
    -------
    force : numpy.ndarray, shape (..., 3)
    torque : numpy.ndarray, shape (..., 3)
        ``(roll, pitch, yaw)`` about the body axes, pitch positive nose up.
    """
    pitch = np.asarray(pitch, dtype=float)
    r_body = body_rotation(np.zeros_like(pitch), pitch, np.zeros_like(pitch))
    r_sp = stroke_plane_rotation(r_body, morphology.beta)
    # nose-up pitch rate is a rotation about -y
    omega = np.stack([np.zeros_like(pitch), -np.asarray(pitch_rate, dtype=float),
                      np.zeros_like(pitch)], axis=-1)
    phi, th, eta, phi_dot, th_dot = stroke_angles(t, stroke, phi_front_deg, phi_front_rate)
    # Planar and symmetric: the right wing is the mirror image of the left through the x-z
    # plane (body y = lab y here), so its force is the left's with y negated and its torque
    # the left's with x and z negated: the sum is twice the left wing's, y force and roll and
    # yaw torques cancelling.
    s, c, s_rate = _wing_state(phi, th, eta, phi_dot, th_dot, r_sp, "left")
    h = np.einsum("...ij,j->...i", r_body, morphology.hinge_body_mm("left") * 1e-3)
    s_dot = cross(omega, s) + s_rate
    u_tip = velocity + cross(omega, h) + morphology.wing_span_mm * 1e-3 * s_dot
    load = wing_load(s, c, h, u_tip, morphology)
    force = 2 * load.force * np.array([1.0, 0.0, 1.0])
    torque = 2 * load.torque * np.array([0.0, 1.0, 0.0])
    return force, body_axes_torque(torque, r_body)


def cycle_mean_load(stroke, morphology, pitch_deg=45.0, phi_front_deg=None, n=720,
                    velocity=(0.0, 0.0, 0.0), pitch_rate=0.0):
    """Wingbeat-mean force (N) and body-axes torque (N·m) for a body held still.

    Returns
    -------
    force : numpy.ndarray, shape (3,)
    torque : numpy.ndarray, shape (3,)
        ``(roll, pitch, yaw)``.
    """
    t = (np.arange(n) + 0.5) / n * stroke.period
    pf = stroke.phi_front_deg if phi_front_deg is None else phi_front_deg
    f, tq = aero_load(t, np.full(n, math.radians(pitch_deg)), np.full(n, pitch_rate),
                      np.broadcast_to(np.asarray(velocity, dtype=float), (n, 3)), stroke,
                      morphology, np.full(n, pf))
    return f.mean(axis=0), tq.mean(axis=0)


@dataclass(frozen=True)
class Trim:
    """Steady flight at a given pitch.

    The front and back stroke angles are chosen so that the wingbeat-mean vertical force
    equals the weight and the mean pitch torque vanishes; the forward velocity so that the
    mean horizontal force vanishes (the flapping wings damp translation, so a small forward
    force becomes a slow steady drift).

    Attributes
    ----------
    phi_front_deg, phi_back_deg : float
        Baseline stroke extremes (deg).
    vx : float
        Steady forward velocity (m/s).
    """

    phi_front_deg: float
    phi_back_deg: float
    vx: float


def mean_pitch_acceleration(stroke: WingStroke, morphology: Morphology, phi_front_deg,
                            pitch_deg: float = 45.0) -> np.ndarray:
    """Wingbeat-mean pitch acceleration (rad/s², nose up) for each front stroke angle.

    The body is held still at ``pitch_deg``; only φ_front varies (φ_back fixed), as in the
    paper's Fig. 5a calculation.

    Parameters
    ----------
    phi_front_deg : array_like, shape (n,)

    Returns
    -------
    numpy.ndarray, shape (n,)
    """
    pf = np.atleast_1d(np.asarray(phi_front_deg, dtype=float))
    torque = [cycle_mean_load(stroke, morphology, pitch_deg, p)[1][1] for p in pf]
    return np.asarray(torque) / morphology.pitch_inertia_kg_m2


def trim(stroke: WingStroke, morphology: Morphology, pitch_deg: float = 45.0) -> Trim:
    """Trim the fly for steady level flight at ``pitch_deg``."""
    weight = morphology.mass_mg * 1e-6 * morphology.gravity
    arm = morphology.body_length_mm * 1e-3

    def residual(p):
        st = replace(stroke, phi_front_deg=p[0], phi_back_deg=p[1])
        f, tq = cycle_mean_load(st, morphology, pitch_deg, n=360, velocity=(p[2], 0.0, 0.0))
        return [f[0] / weight, f[2] / weight - 1.0, tq[1] / (weight * arm)]

    sol = scipy.optimize.least_squares(
        residual, [stroke.phi_front_deg, stroke.phi_back_deg, 0.0], x_scale=[10.0, 10.0, 0.1],
        xtol=1e-12, ftol=1e-12)
    pf, pb, vx = (float(v) for v in sol.x)
    if max(abs(r) for r in sol.fun) > 1e-6 or not (
            PHI_FRONT_MIN_DEG < pf < pb - PHI_FRONT_GAP_DEG and pb < 200):
        raise ValueError(f"cannot trim the fly for steady flight at {pitch_deg}° pitch "
                         f"(residuals {sol.fun}, stroke {pf:.1f}..{pb:.1f}°)")
    return Trim(pf, pb, vx)


def periodic_motion(stroke: WingStroke, morphology: Morphology, pitch_deg: float, vx: float,
                    t: float, n: int = 720):
    """Zero-mean in-stroke oscillation of the body at time ``t`` in trimmed flight.

    The wingbeat-periodic forces make the body oscillate within each stroke; starting on that
    periodic orbit (rather than at rest at an arbitrary phase) avoids a spurious mean drift.

    Returns
    -------
    d_pitch, d_pitch_rate, d_vx, d_vz : float
        Offsets of pitch (rad), pitch rate (rad/s) and velocity (m/s) from their means.
    """
    period = stroke.period
    ts = t + np.arange(n) / n * period
    f, tq = aero_load(ts, np.full(n, math.radians(pitch_deg)), np.zeros(n),
                      np.tile([vx, 0.0, 0.0], (n, 1)), stroke, morphology,
                      np.full(n, stroke.phi_front_deg))
    mass = morphology.mass_mg * 1e-6
    acc = np.column_stack([tq[:, 1] / morphology.pitch_inertia_kg_m2, f[:, 0] / mass,
                           f[:, 2] / mass])
    acc -= acc.mean(axis=0)
    # integrate a periodic zero-mean signal spectrally: X(k) = A(k) / (i ω k)
    spec = np.fft.rfft(acc, axis=0)
    k = np.arange(spec.shape[0])[:, None]
    w = 2 * math.pi / period
    vel_spec = np.where(k > 0, spec / (1j * w * np.maximum(k, 1)), 0.0)
    vel = np.fft.irfft(vel_spec, n=n, axis=0)
    ang = np.fft.irfft(np.where(k > 0, vel_spec / (1j * w * np.maximum(k, 1)), 0.0), n=n,
                       axis=0)
    return float(ang[0, 0]), float(vel[0, 0]), float(vel[0, 1]), float(vel[0, 2])


@dataclass(frozen=True, eq=False)
class FlightResult:
    """Output of :func:`simulate`, one row per output frame from ``-settle_ms``.

    Attributes
    ----------
    t : numpy.ndarray
        Time (s), 0 at the pulse onset.
    x, z : numpy.ndarray
        Centre-of-mass position (m).
    vx, vz : numpy.ndarray
        Its velocity (m/s).
    pitch, pitch_rate : numpy.ndarray
        Body pitch (rad) and its rate (rad/s), positive nose up.
    phi_front : numpy.ndarray
        Front stroke angle commanded (deg).
    phi_front_rate : numpy.ndarray
        Its time derivative (deg/s).
    force : numpy.ndarray, shape (n, 3)
        Aerodynamic force (N), lab frame.
    torque : numpy.ndarray, shape (n, 3)
        Aerodynamic (roll, pitch, yaw) torque (N·m), body axes.
    stroke : WingStroke
        The trimmed baseline stroke (φ_front and φ_back as flown before the control acts).
    config : FlightConfig
    """

    t: np.ndarray
    x: np.ndarray
    z: np.ndarray
    vx: np.ndarray
    vz: np.ndarray
    pitch: np.ndarray
    pitch_rate: np.ndarray
    phi_front: np.ndarray
    phi_front_rate: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    stroke: WingStroke
    config: FlightConfig

    def wing_angles(self, t):
        """Wing angles (rad) at times ``t`` (s), front stroke angle interpolated."""
        pf = np.interp(t, self.t, self.phi_front)
        return stroke_angles(t, self.stroke, pf)[:3]

    def pitch_deviation_deg(self) -> np.ndarray:
        return np.degrees(self.pitch) - self.config.pitch_ref_deg


class _History:
    """Uniformly sampled pitch deviation (deg) and rate (deg/s), for delayed window means.

    Before the first sample the fly is taken to have been in steady flight: both quantities
    zero (their wingbeat means on the periodic orbit it starts on).
    """

    def __init__(self, t0, dt, n):
        self.t0, self.dt = t0, dt
        self.values = np.zeros((n + 1, 2))
        self.integral = np.zeros((n + 1, 2))  # trapezoidal integral from t0
        self.n = 0

    def append(self, values):
        self.values[self.n] = values
        if self.n:
            self.integral[self.n] = (self.integral[self.n - 1]
                                     + 0.5 * self.dt * (self.values[self.n - 1] + values))
        self.n += 1

    def value(self, t):
        if t < self.t0:
            return np.zeros(2)
        x = min((t - self.t0) / self.dt, self.n - 1)
        i = min(int(x), self.n - 2) if self.n > 1 else 0
        w = x - i
        return self.values[i] if self.n == 1 else (1 - w) * self.values[i] + w * self.values[i + 1]

    def _int(self, t):
        x = (t - self.t0) / self.dt
        if x <= 0:
            return np.zeros(2)
        x = min(x, self.n - 1)
        i = min(int(x), max(self.n - 2, 0))
        w = x - i
        v0 = self.values[i]
        v1 = self.values[min(i + 1, self.n - 1)]
        return self.integral[i] + self.dt * w * (v0 + 0.5 * w * (v1 - v0))

    def mean(self, t_from, t_to):
        """Mean over [t_from, t_to] of the piecewise-linear history."""
        return (self._int(t_to) - self._int(t_from)) / (t_to - t_from)


def simulate(config: FlightConfig) -> FlightResult:
    """Integrate the planar flight dynamics.

    The fly starts at rest at the reference pitch with the trimmed stroke, settles for
    ``settle_ms`` under ``settle_controller``, then at t = 0 the pulse starts and
    ``controller`` takes over.

    Returns
    -------
    FlightResult
    """
    m = config.morphology
    stroke = config.stroke
    if config.trim:
        t_ = trim(stroke, m, config.pitch_ref_deg)
        stroke = replace(stroke, phi_front_deg=t_.phi_front_deg, phi_back_deg=t_.phi_back_deg)
        vx0 = t_.vx
    else:
        vx0 = 0.0
    pf_trim = stroke.phi_front_deg
    mass = m.mass_mg * 1e-6
    inertia = m.pitch_inertia_kg_m2
    g = m.gravity
    ref = config.pitch_ref_deg
    dt_frame = 1.0 / config.fps
    dt = dt_frame / config.substeps
    n_frames_pre = round(config.settle_ms * 1e-3 / dt_frame)
    n_frames = n_frames_pre + math.floor(config.end_ms * 1e-3 / dt_frame + 1e-9) + 1
    t0 = -n_frames_pre * dt_frame
    n_steps = (n_frames - 1) * config.substeps
    pulse = config.pulse
    p_on, p_off = pulse.start_ms * 1e-3, (pulse.start_ms + pulse.duration_ms) * 1e-3
    tau_ext = pulse.accel_rad_s2 * inertia
    pf_max = stroke.phi_back_deg - PHI_FRONT_GAP_DEG

    hist = _History(t0, dt, n_steps + 1)  # Δθ (deg), θ̇ (deg/s)
    d_th, d_rate, d_vx, d_vz = periodic_motion(stroke, m, ref, vx0, t0)
    y = np.array([0.0, 0.0, vx0 + d_vx, d_vz, math.radians(ref) + d_th, d_rate])
    out = {k: np.empty(n_frames) for k in ("t", "x", "z", "vx", "vz", "pitch", "pitch_rate",
                                          "phi_front", "phi_front_rate")}
    out_force = np.empty((n_frames, 3))
    out_torque = np.empty((n_frames, 3))
    period = stroke.period
    w_phase = math.radians(stroke.phase_deg)
    # wingbeat mode: update at back flips (φ continuous there), ωt + phase = π/2 + 2πk
    next_flip = None
    held = 0.0

    def deriv(t, y, pf, pf_rate):
        vel = np.array([y[2], 0.0, y[3]])
        f, tq = aero_load(t, y[4], y[5], vel, stroke, m, pf, pf_rate)
        ext = tau_ext if p_on <= t < p_off else 0.0
        acc = (tq[1] + ext) / inertia
        return np.array([y[2], y[3], f[0] / mass, f[2] / mass - g, y[5], acc]), f, tq

    for step in range(n_steps + 1):
        t = t0 + step * dt
        ctrl = config.controller if t >= 0 else config.settle_controller
        hist.append([math.degrees(y[4]) - ref, math.degrees(y[5])])
        if ctrl.mode == "continuous":
            # inputs: one-wingbeat means centred on t - ΔT (no lag for slow signals; they do
            # not see the in-stroke oscillation), causal when ΔT < T/2
            t_hi = min(t, t - ctrl.delay_ms * 1e-3 + period / 2)
            d = hist.mean(t_hi - period, t_hi)
            dphi = float(ctrl.output(d[0], d[1]))
            k_i, k_p = ctrl.gains
            slope = (hist.value(t_hi) - hist.value(t_hi - period)) / period
            rate = k_p * slope[1] + k_i * slope[0]
            if ctrl.limit_deg is not None and abs(dphi) >= ctrl.limit_deg:
                rate = 0.0
        else:
            if next_flip is None or t >= next_flip - 1e-12:
                if next_flip is not None:
                    mean = hist.mean(next_flip - period, next_flip)
                    held = float(ctrl.output(mean[0], mean[1]))
                k = math.floor(((2 * math.pi / period) * t + w_phase - math.pi / 2)
                               / (2 * math.pi)) + 1
                next_flip = (math.pi / 2 + 2 * math.pi * k - w_phase) / (2 * math.pi / period)
            dphi, rate = held, 0.0
        pf = pf_trim + dphi
        if pf < PHI_FRONT_MIN_DEG or pf > pf_max:
            pf, rate = min(max(pf, PHI_FRONT_MIN_DEG), pf_max), 0.0
        k1, f, tq = deriv(t, y, pf, rate)
        if step % config.substeps == 0:
            i = step // config.substeps
            for key, val in (("t", t), ("x", y[0]), ("z", y[1]), ("vx", y[2]), ("vz", y[3]),
                             ("pitch", y[4]), ("pitch_rate", y[5]), ("phi_front", pf),
                             ("phi_front_rate", rate)):
                out[key][i] = val
            out_force[i], out_torque[i] = f, tq
        if step == n_steps:
            break
        k2 = deriv(t + dt / 2, y + dt / 2 * k1, pf, rate)[0]
        k3 = deriv(t + dt / 2, y + dt / 2 * k2, pf, rate)[0]
        k4 = deriv(t + dt, y + dt * k3, pf, rate)[0]
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    return FlightResult(force=out_force, torque=out_torque, stroke=stroke,
                        config=config, **out)


@dataclass(frozen=True)
class PitchForcing:
    """A prescribed sinusoidal body pitch, as for a fly tethered to a gimbal turning it in pitch
    (Dickinson 1999; the paper's supplement: 25°, period 630 ms)::

        θ(t) = θ_ref + Σ_i A_i sin(2π t / T_i)

    Several components (e.g. a second, faster sine) make the pitch acceleration independent of
    the pitch deflection, which a single sine cannot: there ``θ̈ = −ω² Δθ``.

    Attributes
    ----------
    amplitude_deg : tuple of float
        ``A_i`` (deg).
    period_ms : tuple of float
        ``T_i`` (ms), positive.
    """

    amplitude_deg: tuple[float, ...] = (25.0,)
    period_ms: tuple[float, ...] = (630.0,)

    def __post_init__(self):
        a, p = tuple(self.amplitude_deg), tuple(self.period_ms)
        if not a or len(a) != len(p):
            raise ValueError("give one period for every amplitude of the pitch forcing")
        if not all(math.isfinite(x) for x in a + p) or min(p) <= 0:
            raise ValueError("the pitch forcing needs finite amplitudes and positive periods")
        object.__setattr__(self, "amplitude_deg", a)
        object.__setattr__(self, "period_ms", p)

    def _parts(self):
        return [(amp, 2 * math.pi / (per * 1e-3)) for amp, per in
                zip(self.amplitude_deg, self.period_ms, strict=True)]

    def deflection_deg(self, t) -> np.ndarray:
        """``θ − θ_ref`` (deg) at times ``t`` (s)."""
        t = np.asarray(t, dtype=float)
        return sum(amp * np.sin(w * t) for amp, w in self._parts())

    def rate_deg_s(self, t) -> np.ndarray:
        """``θ̇`` (deg/s) at times ``t`` (s)."""
        t = np.asarray(t, dtype=float)
        return sum(amp * w * np.cos(w * t) for amp, w in self._parts())

    def mean_deg(self, t_from, t_to) -> np.ndarray:
        """Mean of ``θ − θ_ref`` (deg) over ``[t_from, t_to]`` (s), exact."""
        a, b = np.asarray(t_from, dtype=float), np.asarray(t_to, dtype=float)
        return sum(amp * (np.cos(w * a) - np.cos(w * b)) / w for amp, w in self._parts()) \
            / (b - a)


def simulate_tethered(config: FlightConfig, forcing: PitchForcing) -> FlightResult:
    """A tethered fly whose body pitch is imposed (:class:`PitchForcing`); its controller
    answers with the front stroke angle.

    The body is held at the origin, in still air, with its pitch following ``forcing`` about
    ``config.pitch_ref_deg`` (the oscillation has been running before the first sample); the
    stroke is trimmed there as in :func:`simulate` (forward speed 0). ``config.controller``
    acts throughout (``settle_controller`` is not used) on the same inputs as in
    :func:`simulate`: one-wingbeat means of the deflection and the rate centred on
    ``t − ΔT`` (continuous mode) or over the wingbeat before each back flip (wingbeat mode),
    here computed exactly from the prescribed motion. The aerodynamic force and torque are
    those of the wings on the moving body.

    Returns
    -------
    FlightResult
        One row per output frame from ``-settle_ms`` to ``end_ms``; ``x``, ``z``, ``vx``,
        ``vz`` are zero.

    Raises
    ------
    ValueError
        A pulse is given (a tethered fly takes none) or the fly cannot be trimmed.
    """
    if config.pulse.accel_rad_s2 != 0:
        raise ValueError("a tethered fly with a prescribed pitch takes no torque pulse")
    m = config.morphology
    stroke = config.stroke
    if config.trim:
        t_ = trim(stroke, m, config.pitch_ref_deg)
        stroke = replace(stroke, phi_front_deg=t_.phi_front_deg, phi_back_deg=t_.phi_back_deg)
    dt = 1.0 / config.fps
    n_pre = round(config.settle_ms * 1e-3 / dt)
    n = n_pre + math.floor(config.end_ms * 1e-3 / dt + 1e-9) + 1
    t = (np.arange(n) - n_pre) * dt
    ctrl = config.controller
    period = stroke.period
    if ctrl.mode == "continuous":
        t_hi = np.minimum(t, t - ctrl.delay_ms * 1e-3 + period / 2)
        d = forcing.mean_deg(t_hi - period, t_hi)
        r = (forcing.deflection_deg(t_hi) - forcing.deflection_deg(t_hi - period)) / period
        dphi = np.asarray(ctrl.output(d, r), dtype=float)
    else:
        # the value set at the last back flip (ωt + phase = π/2 + 2πk) from the beat before it
        w = 2 * math.pi / period
        ph = math.radians(stroke.phase_deg)
        k = np.floor((w * t + ph - math.pi / 2) / (2 * math.pi))
        flip = (math.pi / 2 + 2 * math.pi * k - ph) / w
        d = forcing.mean_deg(flip - period, flip)
        r = (forcing.deflection_deg(flip) - forcing.deflection_deg(flip - period)) / period
        dphi = np.asarray(ctrl.output(d, r), dtype=float)
    pf_max = stroke.phi_back_deg - PHI_FRONT_GAP_DEG
    raw = stroke.phi_front_deg + dphi
    pf = np.clip(raw, PHI_FRONT_MIN_DEG, pf_max)
    moving = (ctrl.mode == "continuous") & (pf == raw)
    if ctrl.limit_deg is not None:
        moving &= np.abs(dphi) < ctrl.limit_deg
    rate = np.where(moving, np.gradient(pf, t), 0.0) if n > 1 else np.zeros(n)
    pitch = np.radians(config.pitch_ref_deg + forcing.deflection_deg(t))
    pitch_rate = np.radians(forcing.rate_deg_s(t))
    force, torque = aero_load(t, pitch, pitch_rate, np.zeros((n, 3)), stroke, m, pf, rate)
    zero = np.zeros(n)
    return FlightResult(t=t, x=zero, z=zero.copy(), vx=zero.copy(), vz=zero.copy(),
                        pitch=pitch, pitch_rate=pitch_rate, phi_front=pf, phi_front_rate=rate,
                        force=force, torque=torque, stroke=stroke, config=config)
