"""Write the bundled wand-calibration sample (sample_data/wand/).

A simulated 19.5 mm wand waved for 200 frames through the lab-like rig (three near-orthogonal
512x512 cameras, f ≈ 6000 px), digitized DLTdv-style (bottom-left origin, first pixel 1) with
0.3 px noise, 10 % dropouts and 5 gross outliers, plus three axis points (origin, +x, +y at
4 mm) and the true calibration for comparison.

    python examples/make_wand_sample.py sample_data/wand
"""

import sys
from pathlib import Path

import numpy as np
import pandas as pd

from calibration import HEDRICK, OPENCV, convert_points, project, write_calibration
from calibration.synthetic import lab_rig, simulate_wand


def main(out: Path, seed: int = 2015) -> None:
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    rig = lab_rig(seed=seed)
    rec = simulate_wand(rig, rng, n_frames=200, convention=HEDRICK)
    pd.DataFrame(rec.to_columns()).to_csv(out / "wand.csv", index=False, float_format="%.4f")
    axis_xyz = np.array([[0.0, 0, 0], [4.0, 0, 0], [0, 4.0, 0]])
    uv = project(rig.dlt, axis_xyz)
    cols = {}
    for p in range(3):
        for c in range(3):
            obs = convert_points(uv[c, p] + 0.2 * rng.standard_normal((5, 2)), OPENCV, HEDRICK,
                                 rig.cameras[c].height)
            cols[f"pt{p + 1}_cam{c + 1}_X"], cols[f"pt{p + 1}_cam{c + 1}_Y"] = obs.T
    pd.DataFrame(cols).to_csv(out / "axis.csv", index=False, float_format="%.4f")
    write_calibration(out / "truth_calibration.toml", rig,
                      comment=f"true cameras of the simulated wand sample (seed {seed})")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "sample_data/wand"))
