"""Fixtures of the pipeline tests: a short movie with outputs made from its exact truth."""

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hullrec.config import ReconstructionConfig
from hullrec.segment import estimate_background, fit_segmenter
from pipeline.movies import FrameWriter, VideoReader
from pipeline.sim.flymodel import FlyModel

SAMPLE = Path(__file__).resolve().parents[2] / "sample_data" / "pitch-up"
CAMS = ("xy", "xz", "yz")
N = 16


@pytest.fixture(scope="module")
def truth_outputs(tmp_path_factory):
    """A 16-frame copy of the sample movie, and outputs in the form of ``hullrec process``'s
    made from its exact truth (kinematics, the rendered fly's hinges and wing model, the
    segmentation levels of its frames): OUT/MOVIE, the movie."""
    root = tmp_path_factory.mktemp("overlay")
    movie = root / "movie"
    movie.mkdir()
    shutil.copy(SAMPLE / "calibration.toml", movie)
    (movie / "movie.toml").write_text("fps = 8000\nonset_frame = 4\n")
    levels = {}
    for cam in CAMS:
        with VideoReader(SAMPLE / f"{cam}.avi") as r:
            frames = [r.read(i) for i in range(N)]
        with FrameWriter(movie / f"{cam}.avi") as w:
            for f in frames:
                w.write(f)
        stack = np.stack(frames).astype(np.float32)
        seg = fit_segmenter(stack, estimate_background(stack), open_px=7)
        levels[cam] = seg.to_dict()
    out = root / "out" / "movie"
    out.mkdir(parents=True)
    truth = pd.read_csv(SAMPLE / "truth.csv").iloc[:N]
    table = truth.iloc[:, :14].copy()
    for part in ("body", "left", "right"):
        table[f"{part}_quality"] = "measured"
    table["status"] = "ok"
    table.loc[5, "left_quality"] = "filled"
    table.loc[9, "right_quality"] = "suspect"
    table.to_csv(out / "kinematics.csv", index=False)
    cfg = ReconstructionConfig()
    fly = FlyModel()
    info = {"movie": str(movie), "calibration": str(movie / "calibration.toml"),
            "cameras": list(CAMS), "frames": N,
            "hinges_body_mm": {s: fly.hinge_body(s).tolist() for s in ("left", "right")},
            # the model's span is tip_extension × the recorded one: the rendered 2.5 mm
            "wing_span_mm": {s: 2.5 / cfg.tip_extension for s in ("left", "right")},
            "segmentation": levels, "settings": cfg.to_dict(), "pin": {"used": True},
            "self_check": {"threshold": 0.75}}
    (out / "reconstruction.json").write_text(json.dumps(info))
    return out, movie
