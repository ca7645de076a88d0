"""A fly drifting out of one camera's view: frames measured, and their accuracy.

    python bench/edge.py [--keep DIR] [--before OLD/kinematics.csv] [--camera xy]
                         [--frames 160] [--image-size 320] [--seed 5]

Generates a pitch-up movie whose fly drifts out of one camera's image half-way
(``hullrec generate --drift-out CAM``), reconstructs it (``hullrec process``'s chain) and prints
the frames per status and per view, the frames whose body and wings were measured, and the
RMS errors against ``truth.csv`` (``pipeline.accuracy``) over the frames fully in view, those
cut by the border and those beyond it. With ``--before`` (the ``kinematics.csv`` of the same
movie made by another version of hullrec, e.g. one that dropped every frame touching a
border) it also prints that table's measured frames and the errors on the frames measured now
and not then.
"""

import argparse
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.accuracy import ACCURACY_FLOORS, accuracy
from pipeline.process import process_movie
from pipeline.sim.generate import GenerateOptions, generate_movie

COLUMNS = [("position_um", "pos µm"), ("body_yaw_deg", "yaw"), ("body_pitch_deg", "pitch"),
           ("body_roll_deg", "roll"), ("stroke_deg", "stroke"), ("deviation_deg", "dev"),
           ("wing_pitch_deg", "w.pitch")]


def measured(table: pd.DataFrame) -> dict:
    """Frames whose body, left and right wing have values (boolean Series each)."""
    return {"body": table.body_pitch_deg.notna() & table.x_mm.notna(),
            "left": table.left_stroke_deg.notna(), "right": table.right_stroke_deg.notna()}


def row(label: str, table: pd.DataFrame, truth: pd.DataFrame, sel) -> str:
    sel = np.asarray(sel, bool)
    n = int(sel.sum())
    if not n:
        return f"{label:34s}{0:7d}" + f"{'-':>9s}" * len(COLUMNS)
    acc = accuracy(table[sel], truth)
    wings = int(table.left_stroke_deg[sel].notna().sum() + table.right_stroke_deg[sel]
                .notna().sum())
    vals = "".join(f"{acc[k]:9.2f}" if np.isfinite(acc[k]) else f"{'-':>9s}" for k, _ in
                   COLUMNS)
    return f"{label:34s}{n:7d}{vals}{wings:8d}"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--keep", type=Path, default=None, help="keep the movie and outputs here")
    ap.add_argument("--before", type=Path, default=None,
                    help="kinematics.csv of the same movie from another hullrec version")
    ap.add_argument("--camera", default="xy", help="the camera the fly drifts out of")
    ap.add_argument("--frames", type=int, default=160)
    ap.add_argument("--image-size", type=int, default=320)
    ap.add_argument("--seed", type=int, default=5)
    args = ap.parse_args()
    root = args.keep or Path(tempfile.mkdtemp(prefix="hullrec-edge-"))
    movie = root / f"drift-{args.camera}"
    if not (movie / "truth.csv").exists():
        generate_movie(movie, GenerateOptions(
            scenario="pitch-up", frames=args.frames, seed=args.seed,
            image_size=(args.image_size, args.image_size), drift_out=args.camera),
            overwrite=True)
    res = process_movie(movie, root / "out")
    table = pd.read_csv(res.out_dir / "kinematics.csv")
    truth = pd.read_csv(movie / "truth.csv")
    views = [c for c in table.columns if c.startswith("view_")]
    print(f"\n{movie}: {len(table)} frames; status {table.status.value_counts().to_dict()}")
    for v in views:
        print(f"  {v}: {table[v].value_counts().to_dict()}")
    now = measured(table)
    print("measured now: " + ", ".join(f"{k} {int(s.sum())}" for k, s in now.items()))
    head = f"{'frames':34s}{'n':>7s}" + "".join(f"{h:>9s}" for _, h in COLUMNS) + \
        f"{'wings':>8s}"
    print("\n" + head)
    print(f"{'floor':34s}{'':7s}" + "".join(f"{ACCURACY_FLOORS[k]:9.2f}" for k, _ in COLUMNS))
    cam = f"view_{args.camera}"
    body = now["body"].to_numpy()
    print(row("all measured", table, truth, body))
    for v in ("full", "cut", "out"):
        print(row(f"{args.camera} {v}", table, truth, body & (table[cam] == v).to_numpy()))
    if args.before is not None:
        before = pd.read_csv(args.before)
        then = measured(before.set_index("frame").reindex(table.frame).reset_index())
        print("\nmeasured before: " + ", ".join(f"{k} {int(s.sum())}" for k, s in then.items()))
        was = then["body"].to_numpy()
        print(row("before, its measured frames", before, truth, was))
        print(row("now, the same frames", table, truth, was))
        print(row("now, the frames newly measured", table, truth, body & ~was))
        for side in ("left", "right"):
            new = now[side].to_numpy() & ~then[side].to_numpy()
            sub = table.copy()
            other = "right" if side == "left" else "left"
            sub[[f"{other}_{q}_deg" for q in ("stroke", "deviation", "pitch")]] = np.nan
            print(row(f"now, {side} wing newly measured", sub, truth, new))
    print(f"\n(RMS against truth.csv: position 3D distance, angles in degrees, yaw and roll "
          f"where |pitch| < 75°; wings: wing angles measured in those frames, both sides; "
          f"outputs in {root})")


if __name__ == "__main__":
    main()
