"""Speed of the per-frame chain on a 512 x 512 three-camera movie at 50 µm voxels.

    python bench/speed.py [--frames 200] [--movie DIR]

Prints side by side, in one process: frame sets per second of (1) merely reading and
thresholding the frames, (2) the full per-frame chain (read → segment → carve → parts → wing
fit), (3) a naive full-grid numpy carve of the same cube (read + threshold + carve), and the
time per stage of the full chain.
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from hullrec.carve import carve_naive
from hullrec.reconstruct import fit_reconstructor, locate_fly
from pipeline.moviedir import open_movie
from pipeline.sim.generate import GenerateOptions, generate_movie


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--movie", type=Path, default=None)
    args = ap.parse_args()
    movie = args.movie
    if movie is None:
        movie = Path(tempfile.mkdtemp(prefix="hullrec-speed-")) / "pitch-up"
        generate_movie(movie, GenerateOptions(scenario="pitch-up", frames=args.frames, seed=2),
                       progress=False)
    with open_movie(movie) as m:
        n = m.n_frames
        t0 = time.perf_counter()
        _, samples = m.sample(48)
        rec = fit_reconstructor(m.calibration, samples)
        t_fit = time.perf_counter() - t0

        t0 = time.perf_counter()
        for i in range(n):
            frames = m.read(i)
            for f, s in zip(frames, rec.segmenters, strict=True):
                _ = f < s.gain(f) * s._full
        t_read = (time.perf_counter() - t0) / n

        t0 = time.perf_counter()
        prev = None
        for i in range(n):
            r = rec(m.read(i), prev_axis=prev)
            prev = r.parts.axis if r.status == "ok" else None
        t_full = (time.perf_counter() - t0) / n

        k = min(n, 20)
        t0 = time.perf_counter()
        for i in range(k):
            frames = m.read(i)
            centre, _ = locate_fly(rec.projections, frames, rec.segmenters)
            masks = [f < s.gain(f) * s._full for f, s in zip(frames, rec.segmenters,
                                                              strict=True)]
            carve_naive(rec.projections, [mk.astype(np.uint8) for mk in masks],
                        centre=centre, half_size_mm=rec.config.cube_half_mm,
                        voxel_mm=rec.config.voxel_mm)
        t_naive = (time.perf_counter() - t0) / k

    print(f"movie: {n} frame sets of 3 x {m.readers['xy'].shape[1]}x"
          f"{m.readers['xy'].shape[0]} px, voxels {rec.config.voxel_mm * 1e3:.0f} µm, cube "
          f"{2 * rec.config.cube_half_mm:.1f} mm; per-movie fit {t_fit:.1f} s")
    print(f"{'job':34s}{'ms/frame set':>14s}{'frame sets/s':>14s}")
    for name, t in (("read + threshold", t_read), ("full per-frame chain", t_full),
                    ("naive full-grid numpy carve", t_naive)):
        print(f"{name:34s}{1e3 * t:14.1f}{1 / t:14.1f}")
    print(f"full chain / (read + threshold) = {t_full / t_read:.2f}")


if __name__ == "__main__":
    main()
