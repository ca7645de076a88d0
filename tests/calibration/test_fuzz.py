"""Damaged calibration inputs (truncated, zero-filled, bit-flipped) end in a one-line
CalibrationError, never another exception: calibration.toml, Hedrick coefficient CSVs, DLTdv
point files and calibration-object POINTS.csv."""

import numpy as np

from calibration import (
    CalibrationError,
    project,
    read_calibration,
    read_dltdv_points,
    read_hedrick_csv,
    read_points_csv,
    write_calibration,
    write_hedrick_csv,
)


def _fuzz_file(tmp_path, fuzz, examples, good: bytes, name: str, read) -> None:
    p = tmp_path / name

    def body(blob):
        p.write_bytes(blob)
        fuzz.check(lambda: read(p), CalibrationError)

    fuzz.run(fuzz.corrupted(good), body, examples)


def test_calibration_toml(rig, tmp_path, fuzz, fuzz_examples):
    write_calibration(tmp_path / "good.toml", rig)
    _fuzz_file(tmp_path, fuzz, fuzz_examples, (tmp_path / "good.toml").read_bytes(),
               "calibration.toml", read_calibration)


def test_hedrick_csv(rig, tmp_path, fuzz, fuzz_examples):
    write_hedrick_csv(tmp_path / "good.csv", rig)
    _fuzz_file(tmp_path, fuzz, fuzz_examples, (tmp_path / "good.csv").read_bytes(),
               "coefs.csv", lambda p: read_hedrick_csv(p, names=rig.names,
                                                       image_size=(512, 512)))


def test_dltdv_and_points_csv(rig, tmp_path, rng, fuzz, fuzz_examples):
    x = rng.uniform(-5, 5, (12, 3))
    uv = np.stack([project(c.dlt, x) for c in rig.cameras])  # (3, 12, 2)
    cols = {f"pt1_cam{k + 1}_{a}": uv[k, :, j] for k in range(3) for j, a in enumerate("XY")}
    dltdv = ",".join(cols) + "\n" + "\n".join(
        ",".join(f"{cols[c][i]:.3f}" for c in cols) for i in range(len(x))) + "\n"
    head = ["x", "y", "z", *(f"{n}_{a}" for n in rig.names for a in "uv")]
    rows = [[*x[i], *uv[:, i].ravel()] for i in range(len(x))]
    points = ",".join(head) + "\n" + "\n".join(",".join(f"{v:.4f}" for v in r)
                                               for r in rows) + "\n"
    _fuzz_file(tmp_path, fuzz, fuzz_examples, dltdv.encode(), "pts.csv", read_dltdv_points)
    _fuzz_file(tmp_path, fuzz, fuzz_examples, points.encode(), "points.csv", read_points_csv)
