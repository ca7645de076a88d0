"""Closed-loop recovery of known controller gains, through movies and reconstruction.

    python bench/closed_loop.py [--keep DIR] [--image-size 256x256] [--vary K,...]

Generates a pitch-up and a pitch-down movie whose simulated flies use known PI gains
(continuous delay); with ``--vary K,...`` instead one movie per family draw K (``hullrec
generate --vary K``: its own fly, rig, image size and footage), pitching up and down in turn
with the same two controllers. It reconstructs them (``hullrec process``), analyses the
reconstructed kinematics and ``truth.csv`` (``hullrec analyze``), and prints the recovered
gains with their confidence intervals, latency and correction time against the truth's, and the
agreement of the wingbeat-mean pitch torque with the simulator's.
"""

import argparse
import tempfile
from pathlib import Path

from pipeline.sim.dynamics import Controller
from pipeline.sim.generate import GenerateOptions, generate_movie
from pipeline.validation import PAPER_SPREAD, closed_loop

#: (scenario, gains, seed): the paper's mean gains pitching up, other gains pitching down
CASES = [
    ("pitch-up", Controller(k_i=0.3, k_p_ms=7.0, delay_ms=6.0), 11),
    ("pitch-down", Controller(k_i=0.45, k_p_ms=5.0, delay_ms=7.5), 12),
]


def _size(text):
    w, h = (int(v) for v in text.lower().split("x"))
    return w, h


def _ci(pair):
    return f"[{pair[0]:.2f}, {pair[1]:.2f}]"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--keep", type=Path, default=None, help="keep the movies here")
    ap.add_argument("--image-size", type=_size, default=(256, 256))
    ap.add_argument("--mm-per-px", type=float, default=0.05)
    ap.add_argument("--vary", default=None, metavar="K,...",
                    help="family draws instead of the two fixed movies")
    args = ap.parse_args()
    root = args.keep or Path(tempfile.mkdtemp(prefix="hullrec-closed-loop-"))
    if args.vary:
        cases = [(f"vary{k:02d}-{CASES[i % 2][0]}", CASES[i % 2][0], CASES[i % 2][1], k,
                  {"vary": k})
                 for i, k in enumerate(int(v) for v in args.vary.split(","))]
    else:
        cases = [(scenario, scenario, ctrl, seed,
                  {"image_size": args.image_size, "mm_per_px": args.mm_per_px})
                 for scenario, ctrl, seed in CASES]
    rows = []
    for name, scenario, ctrl, seed, extra in cases:
        movie = root / name
        if not (movie / "truth.csv").exists():
            generate_movie(movie, GenerateOptions(scenario=scenario, controller=ctrl, seed=seed,
                                                  **extra),
                           overwrite=True, progress=False)
        rows.append(closed_loop(movie, root / "out"))
    print(f"\n{'movie':20s}{'source':8s}{'K_i':>7s}{'95 % CI':>16s}{'K_p ms':>8s}"
          f"{'95 % CI':>16s}{'ΔT ms':>7s}{'95 % CI':>16s}{'rms°':>6s}{'beats':>6s}"
          f"{'latency':>8s}{'corr.':>7s}")
    for r in rows:
        g = r.true_gains
        print(f"{r.name:20s}{'true':8s}{g['K_i']:7.2f}{'':16s}{g['K_p_ms']:8.2f}{'':16s}"
              f"{g['delta_T_ms']:7.2f}")
        for label, s in (("truth", r.from_truth), ("recon", r.reconstructed)):
            c = s["controller"]
            cells = "".join(f"{c[k]:{w}.2f}{_ci(c[k + '_ci']):>16s}"
                            for k, w in (("K_i", 7), ("K_p_ms", 8), ("delta_T_ms", 7)))
            print(f"{'':20s}{label:8s}{cells}{c['rms_deg']:6.2f}{c['n_beats']:6d}"
                  f"{s['latency_ms']:8.2f}{s['correction_time_ms']:7.2f}")
    print(f"\n{'movie':20s}{'source':8s}" + "".join(f"{'Δ' + k:>12s}" for k in PAPER_SPREAD)
          + f"{'in CI':>8s}")
    print(f"{'tolerance':28s}" + "".join(f"{v:12.2f}" for v in PAPER_SPREAD.values()))
    for r in rows:
        for which in ("from_truth", "reconstructed"):
            e, cov = r.errors(which), r.covered(which)
            print(f"{r.name:20s}{which[:5]:8s}" + "".join(f"{e[k]:12.3f}" for k in PAPER_SPREAD)
                  + f"{sum(cov.values()):6d}/3")
    print(f"\n{'movie':20s}{'Δlatency ms':>13s}{'beat ms':>9s}{'Δcorrection ms':>16s}"
          f"{'torque err / range':>20s}")
    for r in rows:
        print(f"{r.name:20s}{r.latency_error_ms:13.2f}{r.beat_period_ms:9.2f}"
              f"{r.correction_error_ms:16.2f}{100 * r.torque_error_fraction:19.1f}%")
    print(f"\n(movies in {root}; CIs from the χ² profile, Δχ² = 3.84)")


if __name__ == "__main__":
    main()
