"""Accuracy against the truth: the per-frame large errors and the self-check's separation."""

import numpy as np
import pandas as pd
import pytest

from pipeline.accuracy import large_errors, separation

ANGLES = ["body_yaw_deg", "body_pitch_deg", "body_roll_deg"] + [
    f"{s}_{q}_deg" for s in ("left", "right") for q in ("stroke", "deviation", "pitch")]


def _table(rng, n=20):
    t = pd.DataFrame({"frame": np.arange(n) - 5})
    for c in ANGLES:
        t[c] = rng.uniform(-60, 60, n)
    return t


def test_large_errors_by_body_frame_and_wings(rng):
    truth = _table(rng)
    m = truth.copy()
    m.loc[3, "body_roll_deg"] += 6.0        # body frame 6° off
    m.loc[4, "body_roll_deg"] += 4.0        # 4°: not large
    m.loc[7, "right_deviation_deg"] += 11.0  # a wing 11° off
    m.loc[8, "left_pitch_deg"] += 40.0      # wing pitch is not counted
    m.loc[9, ["body_yaw_deg", "body_pitch_deg", "body_roll_deg"]] = np.nan
    bad = large_errors(m, truth)
    assert list(bad.index) == list(truth.frame)
    assert bad.iloc[[3, 7]].tolist() == [1.0, 1.0]
    assert np.isnan(bad.iloc[9])
    assert np.nansum(bad) == 2


def test_separation_of_scores(rng):
    bad = np.r_[np.ones(10), np.zeros(30)]
    perfect = np.r_[rng.uniform(0.3, 0.6, 10), rng.uniform(0.8, 1.0, 30)]
    s = separation(perfect, bad, 0.75)
    assert s["auc"] == 1.0 and s["flagged_bad"] == 1.0 and s["flagged_good"] == 0.0
    assert s["frames"] == 40 and s["bad_frames"] == 10
    useless = np.full(40, 0.9)  # every score tied: a coin toss
    assert separation(useless, bad, 0.75)["auc"] == pytest.approx(0.5)
    reversed_ = separation(perfect, 1 - bad, 0.75)
    assert reversed_["auc"] == 0.0
    with_nan = separation(np.r_[perfect, np.nan], np.r_[bad, 1.0], 0.75)
    assert with_nan["frames"] == 40
