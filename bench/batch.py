"""Batch throughput: movies per hour with 1 and 2 worker processes.

    python bench/batch.py [--movies 4] [--frames 400] [--image-size 512x512] [--keep DIR]

Generates ``--movies`` pitch-up movies (different seeds), then runs ``hullrec process``'s batch
(:func:`pipeline.batch.process_all`) over them serially and with two workers, into separate
output folders, and prints wall time and movies per hour for each.
"""

import argparse
import os
import tempfile
import time
from pathlib import Path

from pipeline.batch import process_all
from pipeline.sim.generate import GenerateOptions, generate_movie


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--movies", type=int, default=4)
    ap.add_argument("--frames", type=int, default=400)
    ap.add_argument("--image-size", default="512x512")
    ap.add_argument("--keep", type=Path, default=None)
    args = ap.parse_args()
    size = tuple(int(v) for v in args.image_size.lower().split("x"))
    root = args.keep or Path(tempfile.mkdtemp(prefix="hullrec-batch-"))
    movies = root / "movies"
    for k in range(args.movies):
        m = movies / f"fly{k + 1}"
        if not (m / "truth.csv").exists():
            generate_movie(m, GenerateOptions(scenario="pitch-up", frames=args.frames,
                                              seed=100 + k, image_size=size),
                           overwrite=True, progress=False)
    print(f"{args.movies} movies of {args.frames} frame sets, 3 x {size[0]}x{size[1]} px; "
          f"{os.cpu_count()} cores")
    print(f"{'workers':>8s}{'wall s':>9s}{'s/movie':>9s}{'movies/hour':>13s}{'done':>6s}")
    for workers in (1, 2):
        t0 = time.perf_counter()
        out = process_all([movies], root / f"out{workers}", workers=workers, overwrite=True)
        dt = time.perf_counter() - t0
        done = sum(o.status == "done" for o in out)
        print(f"{workers:8d}{dt:9.1f}{dt / len(out):9.1f}{3600 * len(out) / dt:13.0f}"
              f"{done:6d}", flush=True)


if __name__ == "__main__":
    main()
