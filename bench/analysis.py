"""The paper's analyses on simulated flies with known answers.

Prints:

1. the wing-angle attribution (Fig. 4) of the bundled sample: from its exact kinematics
   (``truth.csv``) and, with ``--sample-out OUT/pitch-up``, from its reconstruction;
2. tethered flies under an imposed sinusoidal pitch (the supplement): the PI gains recovered
   by ``fit-sinusoid`` with 1° noise on φ_front, with and without the true delay, and the
   verdict on an added acceleration term, under one and under two frequencies;
3. the controller model comparison on free flights simulated with known controllers;
4. Fig. 5a-b over a set of simulated flights: the corrective acceleration at the pitch
   extremum against Δφ_front and Δφ_back, R² and slope beside the quasi-steady model.

Only the flight dynamics are simulated (no rendering): each flight's exact 12-DOF kinematics
are analysed as a tracker's table would be.

    python bench/analysis.py [--sample-out out/pitch-up] [--flights 8] [--seed 3]
                             [--experiment-out DIR]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.analysis import analyze_table
from pipeline.analysis.files import attribute_path
from pipeline.analysis.sinusoid import fit_sinusoid
from pipeline.analysis.summary import attribute_table, write_analysis
from pipeline.report import fig5_statistics, write_experiment_report
from pipeline.sim import dynamics as dyn
from pipeline.sim import scenarios

ROOT = Path(__file__).resolve().parents[1]
FPS = 8000.0


def flight_kinematics(controller: dyn.Controller, accel: float, *, frames: int = 440,
                      pre_ms: float = 10.0, phase_deg: float = 0.0):
    """Exact kinematics table and onset frame of a simulated pitch perturbation."""
    return scenarios.flight_kinematics(controller, accel, fps=FPS, frames=frames,
                                       pre_ms=pre_ms, phase_deg=phase_deg)


def _shares(a) -> str:
    return "  ".join(f"{c.label} {c.share_pct:.1f}" for c in a.combinations[1:])


def attribution(sample_out: Path | None) -> None:
    print("1. Which wing angle corrects (share of the all-corrective pitch change, %)")
    truth = pd.read_csv(ROOT / "sample_data" / "pitch-up" / "truth.csv")
    a, _ = attribute_table(truth, FPS, 80)
    print(f"   sample truth.csv      beats {a.baseline_beat}/{a.corrective_beat}: {_shares(a)}")
    if sample_out is not None:
        a, _ = attribute_path(sample_out)
        print(f"   sample reconstructed  beats {a.baseline_beat}/{a.corrective_beat}: "
              f"{_shares(a)}")


def tethered(rng, noise_draws: int = 200) -> None:
    print("2. Tethered flies, K_i 0.3, K_p 8 ms, ΔT 6 ms, 1° noise on φ_front, two periods "
          "of the slowest sine")
    print(f"   {'forcing':<24} {'fit ΔT':>6} {'K_i':>6} {'K_p_ms':>7} {'R²':>6}  acceleration")
    for forcing in (dyn.PitchForcing((25.0,), (630.0,)),
                    dyn.PitchForcing((25.0, 5.0), (630.0, 90.0))):
        cfg = dyn.FlightConfig(controller=dyn.Controller("pi", 0.3, 8.0, 6.0),
                               end_ms=2 * max(forcing.period_ms))
        r = dyn.simulate_tethered(cfg, forcing)
        t, pitch = r.t * 1e3, np.degrees(r.pitch)
        wing = r.phi_front + rng.normal(0, 1.0, len(t))
        label = " + ".join(f"{a:g}°/{p:g} ms" for a, p in zip(forcing.amplitude_deg,
                                                             forcing.period_ms, strict=True))
        for delay in (6.0, 0.0):
            f = fit_sinusoid(t, pitch, wing, delay_ms=delay)
            print(f"   {label:<24} {delay:>6g} {f.K_i:>6.3f} {f.K_p_ms:>7.2f} {f.r2:>6.3f}  "
                  f"{f.verdict}")
        if len(forcing.period_ms) > 1:
            # the F-test's calibration: on a PI fly it should reject at its level, 5 %
            fits = [fit_sinusoid(t, pitch, r.phi_front + rng.normal(0, 1.0, len(t)),
                                 delay_ms=6.0) for _ in range(noise_draws)]
            p = np.array([f.p_value for f in fits])
            kp = np.array([f.K_p_ms for f in fits])
            ki = np.array([f.K_i for f in fits])
            print(f"   over {noise_draws} noise draws (ΔT 6 ms): p < 0.05 in "
                  f"{100 * np.mean(p < 0.05):.1f} % (level 5 %), median p {np.median(p):.2f}; "
                  f"K_i {ki.mean():.4f} ± {ki.std():.4f}, K_p {kp.mean():.3f} ± "
                  f"{kp.std():.3f} ms")


def models() -> None:
    print("3. Controller model comparison on simulated free flights (exact kinematics)")
    cases = [("PI continuous, pitch up", dyn.Controller("pi", 0.3, 7.0, 6.0), 7e3),
             ("PI continuous, pitch down", dyn.Controller("pi", 0.3, 7.0, 6.0), -6e3),
             ("PI once per wingbeat", dyn.Controller("pi", 0.3, 7.0, 6.0, "wingbeat"), 7e3),
             ("P continuous", dyn.Controller("p", 0.3, 7.0, 6.0), 7e3)]
    print(f"   {'true controller':<26} {'best AIC':>8} {'best BIC':>8} {'reading':>10} "
          f"{'ΔAIC':>6}   PI fit (continuous)")
    for label, ctrl, accel in cases:
        table, onset = flight_kinematics(ctrl, accel, phase_deg=37.0)
        _, s = analyze_table(table, FPS, onset)
        m = s["controller_models"]
        pi = m["models"]["pi"]
        print(f"   {label:<26} {m['best_aic']:>8} {m['best_bic']:>8} "
              f"{m['preferred_reading']:>10} {m['reading_delta_aic']:>6.1f}   K_i "
              f"{pi['K_i']:.2f}, K_p {pi['K_p_ms']:.2f} ms, ΔT {pi['delta_T_ms']:.2f} ms")


def fig5(n: int, rng, out: Path | None = None) -> None:
    print(f"4. Fig. 5a-b over {n} simulated PI flights (pulses of ±3-9e3 rad/s², random "
          "stroke phase)")
    rows = []
    t0 = time.perf_counter()
    for k in range(n):
        sign = 1 if k % 2 == 0 else -1
        accel = sign * rng.uniform(3e3, 9e3)
        table, onset = flight_kinematics(dyn.Controller("pi", 0.3, 7.0, 6.0), accel,
                                         phase_deg=float(rng.uniform(0, 360)))
        wb, s = analyze_table(table, FPS, onset)
        if out is not None:  # a movie's outputs, for the experiment summary
            d = out / f"flight{k:02d}"
            d.mkdir(parents=True, exist_ok=True)
            (d / "kinematics.csv").write_text(table.to_csv(index=False, float_format="%.8g"))
            write_analysis(d, wb, {"kinematics": str(d / "kinematics.csv"), **s})
        p = s["peak_acceleration"]
        rows.append({"movie": str(k), "peak_acceleration_rad_s2":
                     p["pitch_acceleration_rad_s2"],
                     "peak_delta_phi_front_deg": p["delta_phi_front_deg"],
                     "peak_delta_phi_back_deg": p["delta_phi_back_deg"],
                     "deflection": s["max_pitch_deflection_deg"]})
    st = fig5_statistics(pd.DataFrame(rows))
    table = pd.DataFrame(rows)
    print(f"   deflections {table.deflection.min():.1f} to {table.deflection.max():.1f}°; "
          f"Δφ_back spread {table.peak_delta_phi_back_deg.min():.3f} to "
          f"{table.peak_delta_phi_back_deg.max():.3f}° ({time.perf_counter() - t0:.0f} s)")
    for key in ("front", "back"):
        line = st[key]
        fmt = "–" if line["r2"] is None else f"{line['r2']:.3f}"
        slope = "–" if line["slope"] is None else f"{line['slope']:.0f}"
        print(f"   Δφ_{key:<5} R² {fmt}, slope {slope} rad/s² per degree (model, body still "
              f"at 45°: {st[f'model_slope_{key}']:.0f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sample-out", type=Path, default=None,
                    help="the sample's reconstruction (OUT/pitch-up from hullrec process)")
    ap.add_argument("--flights", type=int, default=8)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--experiment-out", type=Path, default=None,
                    help="write the Fig. 5 flights' outputs here and draw their experiment "
                         "summary (with the sample's reconstruction when --sample-out is given)")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    attribution(args.sample_out)
    tethered(rng)
    models()
    fig5(args.flights, rng, args.experiment_out)
    if args.sample_out is not None:
        s = json.loads((args.sample_out / "summary.json").read_text())
        m = s["controller_models"]
        print(f"sample reconstructed: best model {m['best_aic']} (AIC) / {m['best_bic']} (BIC), "
              f"reading {m['preferred_reading']} (ΔAIC {m['reading_delta_aic']:+.1f}); peak "
              f"acceleration {s['peak_acceleration']['pitch_acceleration_rad_s2']:.0f} rad/s² "
              f"at Δφ_front {s['peak_acceleration']['delta_phi_front_deg']:.1f}°, Δφ_back "
              f"{s['peak_acceleration']['delta_phi_back_deg']:.1f}°")
    if args.experiment_out is not None:
        if args.sample_out is not None:
            import shutil

            shutil.copytree(args.sample_out, args.experiment_out / args.sample_out.name,
                            dirs_exist_ok=True)
        csv, png = write_experiment_report(args.experiment_out)
        print(f"wrote {csv}, {png} and experiment_summary.json")


if __name__ == "__main__":
    main()
