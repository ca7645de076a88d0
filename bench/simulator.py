"""Simulator figures: hover, the paper's Fig. 7 and Fig. 5a, the -150° correction, render speed.

    python bench/simulator.py

Prints every number the simulator issue asks for. Deflection, correction time (90 % of the
maximum deflection recovered) and the settling time (after which |Δθ| stays within 2°) are
taken on the instantaneous pitch and, in brackets, on its one-wingbeat running mean (which
removes the in-stroke oscillation of about ±0.5°).
"""

import time
from dataclasses import replace

import numpy as np
from scipy.ndimage import uniform_filter1d

from calibration.synthetic import lab_rig
from hullrec.morphology import Morphology
from pipeline.sim.dynamics import (
    Controller,
    FlightConfig,
    Pulse,
    WingStroke,
    cycle_mean_load,
    mean_pitch_acceleration,
    simulate,
    trim,
)
from pipeline.sim.flymodel import FlyModel
from pipeline.sim.render import Optics, Renderer
from pipeline.sim.report import correction_metrics
from pipeline.sim.scenarios import SCENARIOS, flight_config, flight_states, pulse_for_deflection


def smoothed(result):
    """The flight with its pitch replaced by a centred one-wingbeat running mean."""
    k = round(result.config.fps / result.config.stroke.freq_hz)
    return replace(result, pitch=uniform_filter1d(result.pitch, k, mode="nearest"))


def line(name, r):
    a, b = correction_metrics(r), correction_metrics(smoothed(r))

    def f(key, fmt):
        va, vb = a[key], b[key]
        s = lambda v: "never" if v is None else format(v, fmt)  # noqa: E731
        return f"{s(va)} [{s(vb)}]"

    print(f"  {name:<5} max {f('max_deflection_deg', '.1f')}°, 90% at "
          f"{f('correction_time_ms', '.1f')} ms, within ±2° after {f('settled_ms', '.0f')} ms, "
          f"final |Δθ| "
          f"{f('final_error_deg', '.2f')}°, altitude {a['altitude_change_mm']:+.1f} mm")


def main():
    m, s = Morphology(), WingStroke()
    weight = m.mass_mg * 1e-6 * m.gravity
    f0, t0 = cycle_mean_load(s, m, 45.0)
    tr = trim(s, m)
    print("Quasi-steady sanity (body still at 45°, reference stroke 20..170°):")
    print(f"  vertical force / weight {f0[2] / weight:.3f}; pitch torque {t0[1] * 1e9:+.3f} nN·m;"
          f" d(torque)/d(phi_front) "
          f"{(cycle_mean_load(s, m, 45.0, 21.0)[1][1] - t0[1]) * 1e9:+.3f} nN·m/deg")
    print(f"  trimmed steady flight: phi_front {tr.phi_front_deg:.2f}°, phi_back "
          f"{tr.phi_back_deg:.2f}°, forward drift {tr.vx * 1e3:.1f} mm/s")

    t = time.perf_counter()
    hover = simulate(FlightConfig(settle_ms=50, end_ms=250))
    dt = time.perf_counter() - t
    post = hover.t >= 0
    d = hover.pitch_deviation_deg()[post]
    print(f"\nHover under PI, 250 ms (simulated in {dt:.1f} s): mean vertical force / weight "
          f"{np.mean(hover.force[post, 2]) / weight:.4f}, pitch 45 {d.min():+.2f}/{d.max():+.2f}°,"
          f" altitude change {(hover.z[-1] - hover.z[post][0]) * 1e3:+.2f} mm")

    base = FlightConfig(settle_ms=50, end_ms=300, pulse=Pulse(0.0, 0.0, 5.0))
    accel, _ = pulse_for_deflection(replace(base, end_ms=60), 25.0)
    base = replace(base, pulse=replace(base.pulse, accel_rad_s2=accel))
    print(f"\nFig. 7: 5 ms pulse of {accel:.0f} rad/s² (≈ 25° under PI), 300 ms; "
          "instantaneous [wingbeat mean]:")
    for kind in ("pi", "p", "i", "none"):
        line(kind.upper(), simulate(replace(base, controller=Controller(kind))))
    print("  wingbeat-update controller (the paper's scheme):")
    wb = Controller(mode="wingbeat")
    line("PI/wb", simulate(replace(base, controller=wb, settle_controller=wb)))

    big = FlightConfig(controller=Controller(limit_deg=30.0), settle_ms=50, end_ms=200,
                       pulse=Pulse(0.0, 0.0, 5.0))
    a_big, r_big = pulse_for_deflection(big, -150.0)
    print(f"\nLarge perturbation, |Δφ_front| ≤ 30°, pulse {a_big:.0f} rad/s²:")
    line("PI", r_big)

    s5 = WingStroke(phi_back_deg=175.0, thetam_deg=25.0, delta_theta_deg=90.0)
    pf = np.linspace(0.0, 55.0, 23)
    acc = mean_pitch_acceleration(s5, m, pf)
    slope, _ = np.polyfit(pf, acc, 1)
    r2 = np.corrcoef(pf, acc)[0, 1] ** 2
    pf0 = pf[np.argmin(np.abs(acc))]
    print(f"\nFig. 5a (φ_back 175°, θm 25°, δθ 90°, φ_front 0..55°, body still at 45°): slope "
          f"{slope:.1f} rad/s² per degree of φ_front ({np.degrees(slope):.0f} °/s² per °), "
          f"R² {r2:.3f}, zero torque at φ_front ≈ {pf0:.1f}°")

    # render speed: one three-camera frame set of the default movie (3 exposure samples)
    rig = lab_rig(seed=0)
    sc = SCENARIOS["pitch-up"]
    cfg = flight_config(sc, fps=8000, frames=80, controller=Controller())
    res = simulate(replace(cfg, pulse=replace(cfg.pulse, accel_rad_s2=9000.0)))
    model = FlyModel()
    for label, optics in (("default (3 blur samples)", Optics()),
                          ("no motion blur", Optics(exposure_us=0.0))):
        renderer = Renderer(rig, optics, seed=0)
        offs = optics.sample_offsets()
        n = 60
        t = time.perf_counter()
        for i in range(n):
            st = flight_states(res, (i - 40) / 8000 + offs, sc, np.zeros(3))
            renderer.render([model.pose(st.state(k)) for k in range(len(offs))])
        ms = (time.perf_counter() - t) / n * 1e3
        print(f"\nRender, 512x512 x 3 cameras, {label}: {ms:.1f} ms per frame set")


if __name__ == "__main__":
    main()
