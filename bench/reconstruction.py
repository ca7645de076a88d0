"""Reconstruction accuracy against the simulator's truth, for every scenario.

    python bench/reconstruction.py [--frames N] [--keep DIR]

Generates each scenario with the default noise, blur and pin (``hullrec generate``), runs the
reconstruction (``hullrec process``'s chain) and prints the RMS errors beside the issue's
floors, the share of frames with a wing not measured, the frames filled, and the speed.
"""

import argparse
import tempfile
import time
from pathlib import Path

import pandas as pd

from pipeline.accuracy import ACCURACY_FLOORS, accuracy
from pipeline.process import process_movie
from pipeline.sim.generate import GenerateOptions, generate_movie
from pipeline.sim.scenarios import SCENARIOS

COLUMNS = [("position_um", "pos µm"), ("body_yaw_deg", "yaw"), ("body_pitch_deg", "pitch"),
           ("body_roll_deg", "roll"), ("body_rotation_deg", "rot"), ("stroke_deg", "stroke"),
           ("deviation_deg", "dev"),
           ("wing_pitch_deg", "w.pitch"), ("phi_front_deg", "φ_front"),
           ("wing_missing_fraction", "NaN %")]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=None, help="frames per movie (default: "
                    "each scenario's)")
    ap.add_argument("--keep", type=Path, default=None, help="keep the movies here")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    args = ap.parse_args()
    root = args.keep or Path(tempfile.mkdtemp(prefix="hullrec-bench-"))
    rows = []
    for name in args.scenarios.split(","):
        movie = root / name
        if not (movie / "truth.csv").exists():
            generate_movie(movie, GenerateOptions(scenario=name, frames=args.frames,
                                                  seed=args.seed), overwrite=True)
        t0 = time.perf_counter()
        res = process_movie(movie, root / "out")
        dt = time.perf_counter() - t0
        acc = accuracy(pd.read_csv(res.out_dir / "kinematics.csv"),
                       pd.read_csv(movie / "truth.csv"))
        acc.update(scenario=name, seconds=dt, fps=res.frames_per_second,
                   filled=sum(res.filled.values()), frames=res.n_frames)
        rows.append(acc)
        print(f"{name}: {res.n_frames} frames in {dt:.1f} s", flush=True)
    print()
    head = f"{'scenario':18s}" + "".join(f"{h:>9s}" for _, h in COLUMNS) + \
        f"{'filled':>8s}{'fps':>7s}"
    print(head)
    print(f"{'floor':18s}" + "".join(
        f"{ACCURACY_FLOORS[k] * (100 if k == 'wing_missing_fraction' else 1):9.2f}"
        if k in ACCURACY_FLOORS else f"{'-':>9s}" for k, _ in COLUMNS))
    for r in rows:
        vals = "".join(f"{r[k] * (100 if k == 'wing_missing_fraction' else 1):9.2f}"
                       for k, _ in COLUMNS)
        print(f"{r['scenario']:18s}{vals}{r['filled']:8d}{r['fps']:7.1f}")
    print(f"\n(angles: RMS degrees, yaw and roll where |pitch| < 75°, rot: angle between "
          f"measured and true body frames; position: RMS 3D distance; NaN %: frames with a "
          f"wing not measured; filled: wing and body frames interpolated; fps: frame sets "
          f"per second of the per-frame chain; movies in {root})")


if __name__ == "__main__":
    main()
