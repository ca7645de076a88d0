"""Reconstruction accuracy across a family of flies, rigs and footage (``--vary``).

    python bench/generalization.py [--draws 24] [--frames N] [--keep DIR] [--out DIR]
                                   [--only K,...]
    python bench/generalization.py --keep DIR --report OUT [OUT ...]

Each draw k = 1..N is one movie of ``hullrec generate --vary k``, with the scenarios taken in
turn (hover, pitch-up, pitch-down, large-pitch-down, yaw-roll); every fourth draw (k = 4, 8,
...) has its pin removed and every fourth (k = 1, 5, ...) is composited on the real backgrounds
of ``sample_data/backgrounds`` (MIT, a backlit fly rig), on top of the draws that have no pin
of their own. It prints per movie and in summary (median, worst) every RMS error of the
accuracy table against ``truth.csv``, the frames processed, and the head-tail reversals, and
writes the table to ``generalization.csv`` beside the reconstructions; then how well the
self-check's ``fit_score`` separates frames with a large error (body frame more than 5° off, or
a wing's stroke or deviation more than 10°) from the others. ``--report`` prints the same for
runs made before (e.g. two halves run side by side with ``--only``), from their
``generalization.csv`` and reconstructions, the movies in ``--keep``.
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from hullrec.selfcheck import SUSPECT_SCORE
from pipeline.accuracy import ACCURACY_FLOORS, accuracy, large_errors, separation
from pipeline.process import process_movie
from pipeline.sim.generate import GenerateOptions, generate_movie, read_backgrounds

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("hover", "pitch-up", "pitch-down", "large-pitch-down", "yaw-roll")
COLUMNS = [("position_um", "pos µm"), ("body_yaw_deg", "yaw"), ("body_pitch_deg", "pitch"),
           ("body_roll_deg", "roll"), ("stroke_deg", "stroke"), ("deviation_deg", "dev"),
           ("wing_pitch_deg", "w.pitch"), ("phi_front_deg", "φ_front"),
           ("wing_missing_fraction", "NaN %"), ("reversed_fraction", "rev %")]
PERCENT = {"wing_missing_fraction", "reversed_fraction"}


def draws(n: int):
    """(k, scenario, pin removed, real background) of the first ``n`` draws."""
    return [(k, SCENARIOS[(k - 1) % len(SCENARIOS)], k % 4 == 0, k % 4 == 1)
            for k in range(1, n + 1)]


def _fmt(key, v):
    if not np.isfinite(v):
        return f"{'-':>8s}"
    return f"{v * (100 if key in PERCENT else 1):8.2f}"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--draws", type=int, default=24)
    ap.add_argument("--only", default=None, help="comma-separated draw numbers")
    ap.add_argument("--frames", type=int, default=None,
                    help="frames per movie (default: each scenario's)")
    ap.add_argument("--keep", type=Path, default=None, help="keep the movies here")
    ap.add_argument("--out", type=Path, default=None,
                    help="reconstructions here (default: DIR/out)")
    ap.add_argument("--report", type=Path, nargs="+", default=None, metavar="OUT",
                    help="only print the table of earlier runs (their generalization.csv)")
    args = ap.parse_args()
    if args.report:
        if args.keep is None:
            ap.error("--report needs --keep DIR (the movies)")
        table = pd.concat([pd.read_csv(o / "generalization.csv") for o in args.report])
        report(table.sort_values("draw").reset_index(drop=True), args.keep, args.report)
        return
    root = args.keep or Path(tempfile.mkdtemp(prefix="hullrec-generalization-"))
    out = args.out or root / "out"
    out.mkdir(parents=True, exist_ok=True)
    backgrounds = read_backgrounds(ROOT / "sample_data" / "backgrounds")
    only = {int(k) for k in args.only.split(",")} if args.only else None
    rows = []
    for k, scenario, no_pin, real in draws(args.draws):
        if only is not None and k not in only:
            continue
        name = f"vary{k:02d}-{scenario}"
        movie = root / name
        if not (movie / "truth.csv").exists():
            generate_movie(movie, GenerateOptions(
                scenario=scenario, frames=args.frames, seed=k, vary=k, pin=not no_pin,
                backgrounds=backgrounds if real else None), overwrite=True, progress=False)
        truth = pd.read_csv(movie / "truth.csv")
        info = pd.read_json(movie / "truth.json", typ="series")
        row = {"draw": k, "scenario": scenario, "pin": info["fly_model"]["pin"],
               "legs": len(info["fly_model"]["shape"]["legs"]) if info["fly_model"]["legs"]
               else 0, "real_background": real}
        t0 = time.perf_counter()
        try:
            res = process_movie(movie, out)
        except Exception as exc:  # a failed movie is a result of the benchmark
            row.update(failed=f"{type(exc).__name__}: {exc}".splitlines()[0])
            print(f"{name}: FAILED {row['failed']}", flush=True)
            rows.append(row)
            continue
        dt = time.perf_counter() - t0
        acc = accuracy(pd.read_csv(res.out_dir / "kinematics.csv"), truth)
        row.update(acc, seconds=dt, frames=res.n_frames,
                   measured=int(np.isfinite(pd.read_csv(res.out_dir / "kinematics.csv")
                                            ["body_pitch_deg"]).sum()))
        rows.append(row)
        print(f"{name}: {res.n_frames} frames in {dt:.0f} s", flush=True)
    table = pd.DataFrame(rows)
    table.to_csv(out / "generalization.csv", index=False)
    report(table, root, [out])


def report(table: pd.DataFrame, root: Path, outs: list[Path]) -> None:
    """Print the per-movie table, its median and worst, and the self-check's separation."""
    rows = table.to_dict("records")
    print()
    print(f"{'draw':22s}{'pin':>4s}{'legs':>5s}{'bg':>5s}"
          + "".join(f"{h:>8s}" for _, h in COLUMNS) + f"{'frames':>8s}")
    print(f"{'floor':36s}" + "".join(
        _fmt(key, ACCURACY_FLOORS[key]) if key in ACCURACY_FLOORS else f"{'-':>8s}"
        for key, _ in COLUMNS))
    for r in rows:
        head = (f"{int(r['draw']):02d} {r['scenario']:19s}{'y' if r['pin'] else 'n':>4s}"
                f"{int(r['legs']):5d}{'real' if r['real_background'] else 'syn':>5s}")
        if isinstance(r.get("failed"), str):
            print(head + "  FAILED: " + r["failed"])
            continue
        print(head + "".join(_fmt(key, r[key]) for key, _ in COLUMNS)
              + f"{int(r['measured']):5d}/{int(r['frames'])}")
    ok = table[table.get("failed", pd.Series(np.nan, index=table.index)).isna()]
    for label, fn in (("median", np.nanmedian), ("worst", np.nanmax)):
        vals = "".join(_fmt(key, fn(ok[key].to_numpy(float))) if len(ok) else f"{'-':>8s}"
                       for key, _ in COLUMNS)
        print(f"{label:36s}{vals}")
    reversed_movies = int((ok["reversed_fraction"] > 0.5).sum()) if len(ok) else 0
    failed = len(table) - len(ok)
    within = int(np.all([ok[k] <= f for k, f in ACCURACY_FLOORS.items()], axis=0).sum()) \
        if len(ok) else 0
    print(f"\n{len(table)} movies, {failed} failed, {reversed_movies} reversed head to tail "
          f"(most frames), {int((ok['reversed_fraction'] > 0).sum()) if len(ok) else 0} with "
          f"any reversed frame, {within} within every floor; movies in {root}")
    # the self-check: does a low fit_score mark the frames with large errors?
    scores, bad = [], []
    for r in ok.to_dict("records"):
        name = f"vary{int(r['draw']):02d}-{r['scenario']}"
        kin = next((pd.read_csv(o / name / "kinematics.csv") for o in outs
                    if (o / name / "kinematics.csv").is_file()), None)
        if kin is None or "fit_score" not in kin:
            continue
        big = large_errors(kin, pd.read_csv(root / name / "truth.csv"))
        scores.append(kin["fit_score"].to_numpy(float))
        bad.append(big.to_numpy(float))
    if scores:
        s = separation(np.concatenate(scores), np.concatenate(bad), SUSPECT_SCORE)
        if "auc" in s:
            print(f"self-check on {s['frames']} frames, {s['bad_frames']} with a large error: "
                  f"median fit_score {s['median_bad']:.3f} (large error) against "
                  f"{s['median_good']:.3f}; a bad frame scores below a good one with "
                  f"probability {s['auc']:.2f}; below {SUSPECT_SCORE}: "
                  f"{100 * s['flagged_bad']:.0f} % of the bad frames, "
                  f"{100 * s['flagged_good']:.0f} % of the good ones")


if __name__ == "__main__":
    main()
