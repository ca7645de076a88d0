"""Calibration accuracy: flydra's real 5-camera data set and a simulated wand.

    python bench/calibration_accuracy.py [--flydra DIR]

DIR: a folder with flydra's sample calibration (MIT licence), ``cam1.points4cal.dat`` ...
``cam5.points4cal.dat``; without it the real-data part is left out.

Prints, per flydra camera, the reprojection error of our DLT fit beside a plain least-squares
DLT; and for a simulated wand (19.5 mm, 200 frames, 0.3 px noise, 10 % missing, 5 gross
outliers, focal guess 20 % off) the per-camera errors, wand length and score, 3D error against
truth and the outliers found.
"""

import argparse
import time
from pathlib import Path

import numpy as np

from calibration import calibrate_wand, decompose, fit_dlt, fit_similarity, project, triangulate
from calibration.synthetic import lab_rig, simulate_wand


def plain_dlt(x, uv):
    n = len(x)
    a = np.zeros((2 * n, 11))
    a[0::2, 0:3], a[0::2, 3], a[0::2, 8:11] = x, 1, -uv[:, :1] * x
    a[1::2, 4:7], a[1::2, 7], a[1::2, 8:11] = x, 1, -uv[:, 1:2] * x
    return np.linalg.lstsq(a, uv.reshape(-1), rcond=None)[0]


def flydra(folder: Path) -> None:
    print("flydra sample calibration (real data), per camera:")
    print(f"{'camera':<7} {'points':>6} {'plain_rms':>10} {'rms_px':>8} {'mean_px':>8}")
    for k in range(1, 6):
        t = np.loadtxt(folder / f"cam{k}.points4cal.dat")
        x, uv = t[:, :3], t[:, 4:6]
        plain = np.sqrt(np.mean((project(plain_dlt(x, uv), x) - uv) ** 2))
        fit = fit_dlt(x, uv)
        print(f"cam{k:<4} {fit.n_points:>6} {plain:>10.4f} {fit.rms_px:>8.4f} {fit.mean_px:>8.4f}")


def wand(seed: int) -> None:
    rig = lab_rig(seed=7)
    rng = np.random.default_rng(seed)
    rec = simulate_wand(rig, rng, n_frames=200, noise_px=0.3, missing=0.1, n_outliers=5)
    t0 = time.perf_counter()
    res = calibrate_wand(rec.uv, 19.5, image_sizes=[(512, 512)] * 3, focal_px=1.2 * 6000,
                         names=rig.names)
    dt = time.perf_counter() - t0
    print(f"\nsimulated wand (seed {seed}), calibrated in {dt:.1f} s:")
    for cam, true in zip(res.calibration.cameras, rig.cameras, strict=True):
        s = cam.stats
        f_true = decompose(true.dlt).fx
        print(f"  {cam.name}: rms_px {s['rms_px']:.3f}, mean_px {s['mean_px']:.3f}, "
              f"n {s['n_points']}, focal {s['focal_px']:.0f} px (true {f_true:.0f})")
    lengths = res.wand_lengths[np.isfinite(res.wand_lengths)]
    print(f"  wand length {np.mean(lengths):.4f} mm ({100 * (np.mean(lengths) / 19.5 - 1):+.4f} %)"
          f", score {res.wand_score:.3f}, frames with both ends {len(lengths)}")
    est, true = res.wand_points.reshape(-1, 3), rec.points.reshape(-1, 3)
    sim = fit_similarity(est, true, with_scale=False)
    err = np.linalg.norm(sim.apply(est) - true, axis=1)
    ok = np.isfinite(err)
    uv = rec.uv.reshape(-1, 3, 2).copy()
    uv[rec.outliers.reshape(-1, 3)] = np.nan
    ref = np.linalg.norm(triangulate(rig.dlt, uv.transpose(1, 0, 2)).points - true, axis=1)
    both = ok & np.isfinite(ref)
    print(f"  3D error after rigid alignment: rms {1e3 * np.sqrt(np.mean(err[ok] ** 2)):.1f} µm, "
          f"max {1e3 * err[ok].max():.1f} µm (true cameras on the same points: rms "
          f"{1e3 * np.sqrt(np.mean(ref[both] ** 2)):.1f} µm, max {1e3 * ref[both].max():.1f} µm)")
    usable = (np.isfinite(rec.uv[..., 0]).sum(axis=2) >= 2)[..., None] & rec.outliers
    dropped = np.isnan(res.wand_points[..., 0])[..., None] & usable
    n_obs = int(np.isfinite(rec.uv[..., 0]).sum())
    print(f"  gross outliers: {int(rec.outliers.sum())} planted, {int(usable.sum())} on points "
          f"seen by 2+ cameras; flagged {int((res.wand_outliers & usable).sum())}, left out with "
          f"their point {int((dropped & ~res.wand_outliers).sum())}; other observations flagged "
          f"{int((res.wand_outliers & ~rec.outliers).sum())} of {n_obs}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--flydra", type=Path, default=None,
                    help="flydra's sample calibration folder (real data; optional)")
    ap.add_argument("--seeds", type=int, nargs="*", default=[195, 1, 2])
    args = ap.parse_args()
    if args.flydra is not None and args.flydra.is_dir():
        flydra(args.flydra)
    else:
        print("(no flydra data given: --flydra DIR; real-data part left out)")
    for s in args.seeds:
        wand(s)
