"""Tracking helpers: hinge from span lines, Hampel, gap filling, continuity choice, track()."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hullrec.angles import body_rotation, stroke_plane_rotation, wing_vectors
from hullrec.config import ReconstructionConfig
from hullrec.parts import FrameParts, WingPart
from hullrec.track import (
    _fill,
    choose_by_continuity,
    direction_outliers,
    fit_hinge,
    hampel,
    lowpass_gap,
    running_median,
    track,
    trend_outliers,
    unwrap_robust,
)


def test_fit_hinge_recovers_the_common_point(rng):
    h = np.array([0.55, 0.25, 0.5])
    d = rng.normal(size=(50, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    tips = h + 2.4 * d
    tips[:3] += 1.0  # a few bad lines are trimmed
    np.testing.assert_allclose(fit_hinge(tips, d), h, atol=1e-9)


def test_hampel_flags_spikes_only(rng):
    x = np.sin(np.linspace(0, 6, 200)) + rng.normal(0, 0.002, 200)
    x[[40, 120]] += 1.0
    x[80] = np.nan
    out = hampel(x, 3, 4.0)
    assert set(np.flatnonzero(out)) == {40, 120}


def test_trend_outliers_at_a_stroke_reversal(rng):
    # a stroke angle at 8000 fps, 250 Hz: a bad frame right at the reversal
    t = np.arange(400)
    x = 10 + 75 * (1 - np.cos(2 * np.pi * 250 * t / 8000)) + rng.normal(0, 0.5, len(t))
    x[[16, 17, 112, 250]] += [28.0, 25.0, -20.0, 15.0]  # two adjacent at a reversal
    x[200] = np.nan
    assert not hampel(x, 3, 4.0)[16]  # the values' spread there hides it from Hampel
    out = trend_outliers(x, 3, 4.0)
    assert set(np.flatnonzero(out)) == {16, 17, 112, 250}


def test_trend_outliers_beside_a_gap(rng):
    # a wing being lost: its last frame before a gap is far off, its window one-sided
    t = np.arange(200)
    x = 10 + 75 * (1 - np.cos(2 * np.pi * 250 * t / 8000)) + rng.normal(0, 0.5, len(t))
    x[104:110] = np.nan
    x[103] += 30.0
    out = trend_outliers(x, 3, 4.0)
    assert set(np.flatnonzero(out)) == {103}


def test_trend_outliers_spare_good_frames_beside_a_gap_at_a_reversal(rng):
    # a stroke with sharp reversals (a smoothed triangle, as fly strokes are) and a gap just
    # after a reversal: frames whose neighbours lie on one side only are extrapolated, which
    # near a reversal runs several times farther off than a two-sided fit; the good frames
    # beside the gap stay (at twice the threshold 23 of these 60 were taken), a bad one is
    # still found
    t = np.arange(200)
    w = 2 * np.pi * 250 * t / 8000
    beside, false_alarms = [128, 130, 137], 0
    for _ in range(20):
        x = 90 + 80 * np.arcsin(0.9 * np.cos(w)) / np.arcsin(0.9) + rng.normal(0, 0.5, len(t))
        x[129] = np.nan  # the reversal at frame 128
        x[131:137] = np.nan
        false_alarms += int(trend_outliers(x, 3, 4.0)[beside].sum())
        x[137] += 30.0
        assert trend_outliers(x, 3, 4.0)[137]
    assert false_alarms <= 6


def test_trend_outliers_spare_a_clean_series(rng):
    t = np.arange(400)
    x = 75 * np.sin(2 * np.pi * 250 * t / 8000) + rng.normal(0, 0.5, len(t))
    assert trend_outliers(x, 3, 4.0).sum() <= 1  # four sigmas: one false alarm at most


def test_fill_keeps_the_turning_point():
    t = np.arange(64)
    x = np.cos(2 * np.pi * t / 32)  # a stroke reversal at t = 32
    y = x.copy()
    y[30:35] = np.nan
    filled, mask = _fill(y, max_gap=8)
    assert mask[30:35].all() and mask.sum() == 5
    np.testing.assert_allclose(filled[30:35], x[30:35], atol=1e-2)
    assert filled[32] > 0.99  # a monotone interpolant would stop at 0.92
    y[10:25] = np.nan  # longer than max_gap: left NaN
    filled, mask = _fill(y, max_gap=8)
    assert np.isnan(filled[10:25]).all()


def test_a_gap_between_runs_a_turn_apart_is_not_filled_around_the_circle(rng):
    """Outliers that walk round the circle leave an unwrapped stroke a turn higher after
    them; a periodic series is unwrapped again once they are out, so that the gap beside
    them is filled across the true motion, not through a full turn."""
    from hullrec.config import ReconstructionConfig
    from hullrec.track import _clean

    t = np.arange(160)
    x = 1.5 + 1.2 * np.cos(2 * np.pi * t / 32)
    raw = x + rng.normal(0.0, 0.01, len(t))  # measured, 0.6° noise
    raw[48:] += 2 * np.pi  # the runs either side of the gap a turn apart
    raw[42:48] = np.nan
    cfg = ReconstructionConfig()
    out, filled = _clean(raw, cfg, 8000.0, "savgol", window=5, trend=True, periodic=True)
    assert filled[42:48].all()
    assert np.max(np.abs(np.angle(np.exp(1j * (out - x))))) < 0.06  # radians
    out, _ = _clean(raw, cfg, 8000.0, "savgol", window=5, trend=True)
    assert np.max(np.abs(np.angle(np.exp(1j * (out - x))))) > 1.0  # not periodic: round


def test_an_outlier_half_a_turn_off_does_not_unwrap_the_rest_a_turn_away():
    """numpy.unwrap follows a wrong value half a turn off and carries a turn to every later
    frame; unwrapped against the median of the last values, the series keeps its level (the
    outlier stays an outlier)."""
    t = np.arange(60)
    x = 1.2 * np.sin(2 * np.pi * t / 32) + 1.4  # radians, up to 2.6
    raw = np.angle(np.exp(1j * x))
    raw[30] = np.angle(np.exp(1j * (x[30] + 3.3)))  # half a turn off (and wrapped)
    raw[31:34] = np.nan
    out = unwrap_robust(raw)
    keep = np.isfinite(out) & (t != 30)
    np.testing.assert_allclose(out[keep], x[keep], atol=1e-9)
    plain = raw.copy()
    fin = np.isfinite(plain)
    plain[fin] = np.unwrap(plain[fin])
    assert np.abs(plain[34:] - x[34:]).min() > 6.0  # numpy's: a turn away after it


def test_continuity_picks_the_smooth_series():
    truth = np.linspace(0.5, 2.5, 40)
    mirror = np.pi - truth
    cand = np.column_stack([truth, mirror])
    cand[[5, 17, 30]] = cand[[5, 17, 30], ::-1]  # best-scored candidate is wrong there
    scores = np.full((40, 2), 0.8)
    scores[:, 1] = 0.799
    pick = choose_by_continuity(cand, scores)
    chosen = cand[np.arange(40), pick]
    np.testing.assert_allclose(chosen, truth)


def test_continuity_rejects_a_mirror_that_bends():
    # both continuations change by the same amount per frame, so only the second difference
    # (the bend of the mirror at frame 20) tells them apart; the mirror scores a hair better
    t = np.arange(40)
    truth = 1.0 + 0.1 * t
    mirror = np.where(t < 20, truth, 1.0 + 0.1 * (40 - t))
    cand = np.column_stack([mirror, truth])
    scores = np.column_stack([np.full(40, 0.801), np.full(40, 0.8)])
    pick = choose_by_continuity(cand, scores)
    np.testing.assert_allclose(cand[np.arange(40), pick], truth)
    # without the curvature term the better-scored mirror wins
    flat = choose_by_continuity(cand, scores, curvature=0.0)
    assert np.all(flat[20:] == 0)


def test_continuity_bridges_a_short_gap():
    # clear before a 3-frame gap, a hair in favour of the mirror after it: bridged, the path
    # remembers where it was; without bridging it starts afresh and takes the mirror
    t = np.arange(40)
    truth = 0.5 + 0.03 * t
    cand = np.column_stack([truth, np.pi - truth])
    cand[20:23] = np.nan
    scores = np.column_stack([np.full(40, 0.8), np.full(40, 0.801)])
    scores[:20] = [0.9, 0.5]
    after = np.arange(23, 40)
    bridged = choose_by_continuity(cand, scores, max_gap=8)
    np.testing.assert_allclose(cand[after, bridged[after]], truth[after])
    fresh = choose_by_continuity(cand, scores, max_gap=0)
    assert np.all(fresh[after] == 1)


def _parts(n, rng):
    """Synthetic per-frame parts of a fly flapping symmetric wings at a known attitude."""
    t = np.arange(n) / 8000
    yaw, pitch, roll = 0.3, np.radians(45 + 10 * np.sin(2 * np.pi * 40 * t)), 0.1
    phi = np.radians(95 + 75 * np.sin(2 * np.pi * 250 * t))
    eta = np.radians(90 + 50 * np.cos(2 * np.pi * 250 * t))
    hinge = {"left": np.array([0.55, 0.25, 0.5]), "right": np.array([0.55, -0.25, 0.5])}
    out = []
    for k in range(n):
        r = body_rotation(yaw, pitch[k], roll)
        rsp = stroke_plane_rotation(r, np.pi / 4)
        c0 = np.array([1.0, 2.0, 3.0])
        wings = {}
        for side in ("left", "right"):
            s, c = wing_vectors(phi[k], 0.0, eta[k], rsp, side)
            h = c0 + r @ hinge[side]
            wings[side] = WingPart(1000, h + 2.4 * s, s, h + 0.3 * s, c, score=0.9)
        axis = r[:, 0] * (1 if k % 2 else -1)  # unsigned: flips every other frame
        out.append(FrameParts(c0, axis, r[:, 1], r[:, 2], True, 5000, 100, wings["left"],
                              wings["right"]))
    return out, (yaw, pitch, roll, phi, eta), hinge


def test_track_recovers_the_angles(rng):
    parts, (yaw, pitch, roll, phi, eta), hinge = _parts(160, rng)
    k = track(parts, 8000.0, ReconstructionConfig(), hinges=hinge)
    np.testing.assert_allclose(k.yaw, yaw, atol=1e-3)
    np.testing.assert_allclose(k.pitch, pitch, atol=2e-3)  # zero-phase low-pass at 400 Hz
    np.testing.assert_allclose(k.roll, roll, atol=1e-3)
    for side in ("left", "right"):
        p, th, e = (a[5:-5] for a in k.wings[side])  # smoothing ends are less exact
        assert np.max(np.abs(p - phi[5:-5])) < np.radians(0.5)
        assert np.max(np.abs(th)) < np.radians(0.5)
        assert np.max(np.abs(e - eta[5:-5])) < np.radians(0.5)
        assert (k.quality[side] == "measured").all()
    # without hinges it finds them from the span lines
    k2 = track(parts, 8000.0, ReconstructionConfig())
    np.testing.assert_allclose(k2.hinges["left"], hinge["left"], atol=1e-6)


def test_a_stroke_outlier_at_a_reversal_does_not_turn_the_leading_edge_prior(rng):
    """Two frames just after a reversal whose tips read 40° past it, while the mirror-image
    rotation fits a hair better there: the pitch follows the true rotation, because the
    leading-edge prior reads the cleaned stroke (the raw one turns round at the outliers and
    the prior then favours the mirror)."""
    parts, (yaw, pitch, roll, phi, eta), hinge = _parts(160, rng)
    turn = 40  # a dorsal reversal: phi peaks there, and falls after it
    for k in range(turn + 1, turn + 7):
        r = body_rotation(yaw, pitch[k], roll)
        rsp = stroke_plane_rotation(r, np.pi / 4)
        wings = {}
        for key, side in (("a", "left"), ("b", "right")):
            w = getattr(parts[k], key)
            _, mirror = wing_vectors(phi[k], 0.0, np.pi - eta[k], rsp, side)
            w = replace(w, alt_chord=mirror, alt_score=w.score + 0.05)
            if k - turn in (2, 3):
                s, _ = wing_vectors(phi[k] + np.radians(40), 0.0, eta[k], rsp, side)
                w = replace(w, tip=parts[k].centroid + r @ hinge[side] + 2.4 * s, axis=s)
            wings[key] = w
        parts[k] = replace(parts[k], **wings)
    k = track(parts, 8000.0, ReconstructionConfig(), hinges=hinge)
    for side in ("left", "right"):
        err = np.degrees(np.abs(k.wings[side][2] - eta))[turn - 2:turn + 10]
        assert err.max() < 5.0


def test_track_gaps_and_missing_frames(rng):
    parts, _, hinge = _parts(160, rng)
    for i in (50, 51, 52):
        parts[i] = FrameParts.missing()
    for i in range(100, 130):
        parts[i] = FrameParts.missing()
    k = track(parts, 8000.0, ReconstructionConfig(max_gap_frames=8), hinges=hinge)
    assert (k.quality["body"][50:53] == "filled").all()
    assert (k.quality["body"][100:130] == "missing").all()
    assert np.isnan(k.pitch[100:130]).all() and np.isfinite(k.pitch[50:53]).all()
    assert k.filled["body"] == 3


def _turning(n, rng, noise_deg=0.3):
    """Unit vectors turning 0.5° per frame about x, with ``noise_deg`` of scatter."""
    a = np.radians(0.5 * np.arange(n))
    v = np.column_stack([np.zeros(n), np.cos(a), np.sin(a)])
    v += rng.normal(0, np.radians(noise_deg), v.shape)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_direction_outliers_find_a_run_turned_away(rng):
    v = _turning(200, rng)
    assert direction_outliers(v, 16, 4.0).sum() <= 2  # a clean series: hardly any
    turn = Rotation.from_rotvec([np.radians(40.0), 0, 0]).as_matrix()
    v[100:107] = v[100:107] @ turn.T  # a run of 7 frames read 40° off
    v[150] = np.nan
    out = direction_outliers(v, 16, 4.0)
    assert out[100:107].all() and out.sum() <= 7 + 2 and not out[150]


def _turn_dorsal(parts, frames, deg=50.0):
    """The parts with these frames' dorsal side and sagittal normal turned ``deg`` in roll."""
    out = list(parts)
    for i in frames:
        p = out[i]
        turn = Rotation.from_rotvec(np.radians(deg) * p.axis).as_matrix()
        out[i] = replace(p, dorsal=turn @ p.dorsal, sag_normal=turn @ p.sag_normal)
    return out


def test_track_interpolates_a_dorsal_side_turned_away(rng):
    """A run of frames whose own dorsal side and sagittal normal are read 50° off in roll:
    flagged ``turned``, their roll interpolated from the frames around them and their wings
    read in that interpolated frame; a run longer than ``max_gap_frames`` too, as long as the
    roll's low-pass allows (:func:`lowpass_gap`: 19 frames at 8 kHz and 200 Hz), and a run
    longer than that is left missing, body and wings."""
    clean, (_, _, roll, phi, eta), hinge = _parts(160, rng)
    bad, long = range(60, 66), range(100, 112)  # the second longer than max_gap_frames (8)
    parts = _turn_dorsal(clean, [*bad, *long])
    assert lowpass_gap(8, 8000.0, 200.0) == 19
    k = track(parts, 8000.0, ReconstructionConfig(max_gap_frames=8), hinges=hinge)
    assert k.turned[list(bad)].all() and k.turned[list(long)].all()
    assert k.turned.sum() <= len(bad) + len(long) + 2
    assert np.max(np.abs(k.roll - roll)[10:150]) < np.radians(1.0)
    assert (k.quality["body"][[*bad, *long]] == "filled").all()
    for side in ("left", "right"):
        for run in (bad, long):
            p, th, e = (a[list(run)] for a in k.wings[side])
            assert np.max(np.abs(p - phi[list(run)])) < np.radians(1.0)
            assert np.max(np.abs(th)) < np.radians(1.0)
            assert np.max(np.abs(e - eta[list(run)])) < np.radians(1.0)
    # a roll low-passed at 500 Hz bridges only max_gap_frames (8 > 8000 / 1000 - 1): the long
    # run is left missing, body and wings, with no frame to read it in
    assert lowpass_gap(8, 8000.0, 500.0) == 8
    k = track(parts, 8000.0, ReconstructionConfig(max_gap_frames=8, roll_cutoff_hz=500.0),
              hinges=hinge)
    assert k.turned[list(long)].all()
    assert np.isnan(k.roll[list(long)]).all() and (k.quality["body"][list(long)] == "missing").all()
    assert np.isnan(k.wings["left"][0][list(long)]).all()
    assert np.max(np.abs(k.roll - roll)[10:90]) < np.radians(1.0)


@pytest.mark.parametrize("length", [19, 21, 26, 34, 40])
def test_track_never_bridges_a_turned_run_through_its_own_bad_frames(rng, monkeypatch, length):
    """A run of dorsal sides turned 50° away, as long as the bridge (19 frames at 8 kHz) or
    longer: up to the bridge it is filled and right; beyond it, where the middle of the run
    may go uncaught (most of the frames around it are turned too), the bridge fills no frame
    of it: its quality and roll are those without the bridge (``lowpass_gap`` giving
    ``max_gap_frames``)."""
    from hullrec import track as track_module

    clean, (_, _, roll, _, _), hinge = _parts(200, rng)
    run = range(80, 80 + length)
    parts = _turn_dorsal(clean, run)
    cfg = ReconstructionConfig(max_gap_frames=8)
    k = track(parts, 8000.0, cfg, hinges=hinge)
    q, err = k.quality["body"], np.abs(k.roll - roll)
    assert np.all(err[10:75] < np.radians(1.0)) and np.all(err[90 + length:190] < np.radians(1.0))
    if length <= 19:
        assert (q[list(run)] == "filled").all() and np.all(err[list(run)] < np.radians(1.0))
        return
    monkeypatch.setattr(track_module, "lowpass_gap", lambda max_gap, fps, cutoff: int(max_gap))
    plain = track(parts, 8000.0, cfg, hinges=hinge)
    np.testing.assert_array_equal(q, plain.quality["body"])
    np.testing.assert_allclose(k.roll, plain.roll, equal_nan=True)
    assert (q[list(run)] != "filled").sum() >= length - 8


def test_fill_bridges_a_longer_gap_only_where_every_frame_is_ok():
    x = np.sin(np.linspace(0.0, 3.0, 120))
    y = x.copy()
    y[20:32] = np.nan  # 12 frames
    y[50:62] = np.nan
    ok = np.ones(120, bool)
    ok[55] = False  # one frame of the second gap not ok: only max_gap applies there
    out, filled = _fill(y, 8, wide=(20, ok))
    assert filled[20:32].all() and not filled[50:62].any() and filled.sum() == 12
    np.testing.assert_allclose(out[20:32], x[20:32], atol=1e-3)
    assert np.isnan(out[50:62]).all()
    assert not _fill(y, 8, wide=(11, ok))[1].any()  # longer than long_gap: left
    assert _fill(y, 8, wide=(12, ok))[1][20:32].all()  # exactly long_gap: bridged
    assert not _fill(y, 8)[1].any()
    # gaps closer together than the context are judged by their span together: 12 + 3 + 6
    z = x.copy()
    z[20:32] = np.nan
    z[35:41] = np.nan
    out, filled = _fill(z, 8, wide=(20, np.ones(120, bool)))
    assert not filled[20:32].any() and filled[35:41].all()  # the short one by max_gap
    assert _fill(z, 8, wide=(21, np.ones(120, bool)))[1][20:41].sum() == 18
    # at the movie's ends: never
    e = x.copy()
    e[:12] = np.nan
    e[-12:] = np.nan
    assert not _fill(e, 8, wide=(20, np.ones(120, bool)))[1].any()


def test_lowpass_gap_is_half_the_cutoffs_period_never_less_than_max_gap():
    assert lowpass_gap(8, 8000.0, 400.0) == 9
    assert lowpass_gap(8, 6000.0, 400.0) == 8
    assert lowpass_gap(3, 6000.0, 400.0) == 6
    assert lowpass_gap(8, 8000.0, 0.0) == 8  # no low-pass: max_gap_frames
    assert lowpass_gap(0, 8000.0, float("nan")) == 0
    assert lowpass_gap(8, float("inf"), 200.0) == 8


def test_frames_read_the_other_way_round_are_flagged_flipped(rng):
    """Frames whose own reading is reversed head to tail (axis and sagittal normal turned
    round) or dorsal to ventral (dorsal side and normal turned round) in a movie that reads
    the other way: flagged ``flipped``, and only those; the tracking turns them the movie's
    way, so they are not ``turned`` and their body is unchanged."""
    parts, (yaw, pitch, roll, _, _), hinge = _parts(160, rng)
    # each frame read as the movie reads (the fixture's axes are unsigned)
    parts = [replace(p, axis=-p.axis) if k % 2 == 0 else p for k, p in enumerate(parts)]
    signed = list(parts)
    head, back = range(40, 44), range(90, 93)
    for i in head:
        p = parts[i]
        parts[i] = replace(p, axis=-p.axis, sag_normal=-p.sag_normal)
    for i in back:
        p = parts[i]
        parts[i] = replace(p, dorsal=-p.dorsal, sag_normal=-p.sag_normal)
    k = track(parts, 8000.0, ReconstructionConfig(), hinges=hinge)
    assert np.flatnonzero(k.flipped).tolist() == [*head, *back]
    assert not k.turned[[*head, *back]].any()
    inner = slice(5, -5)
    for got, want in ((k.yaw, yaw), (k.pitch, pitch), (k.roll, roll)):
        np.testing.assert_allclose(got[inner], np.broadcast_to(want, got.shape)[inner],
                                   atol=np.radians(0.5))
    assert not track(signed, 8000.0, ReconstructionConfig(), hinges=hinge).flipped.any()


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="voxel_mm"):
        ReconstructionConfig(voxel_mm=-1)


def test_a_body_that_holds_more_voxels_than_around_it_is_interpolated(rng):
    """Once a wingbeat the two wings overlap over the body and join it: the body holds 30 %
    more voxels and its axis tilts by 12°. Those frames' body is interpolated (``filled``),
    and their wings are read in the interpolated body frame."""
    parts, (_, pitch, _, phi, _), hinge = _parts(160, rng)
    tilt = Rotation.from_rotvec([0.0, np.radians(12.0), 0.0]).as_matrix()
    hit = np.flatnonzero((np.arange(160) % 32 >= 10) & (np.arange(160) % 32 < 13))
    for i in hit:
        p = parts[i]
        parts[i] = replace(p, axis=tilt @ p.axis, dorsal=tilt @ p.dorsal,
                           body_count=int(1.3 * p.body_count))
    k = track(parts, 8000.0, ReconstructionConfig(), hinges=hinge)
    inner = slice(5, -5)
    np.testing.assert_allclose(k.pitch[inner], pitch[inner], atol=np.radians(0.3))
    assert (k.quality["body"][hit] == "filled").all()
    # at the movie's start the same frames cannot be bridged: kept as measured
    ends, _, _ = _parts(160, rng)
    for i in (0, 1, 2):
        ends[i] = replace(ends[i], body_count=int(1.3 * ends[i].body_count))
    k = track(ends, 8000.0, ReconstructionConfig(), hinges=hinge)
    assert (k.quality["body"][:3] == "measured").all()
    for side in ("left", "right"):
        assert np.nanmax(np.abs(k.wings[side][0][inner] - phi[inner])) < np.radians(1.0)


def test_running_median_keeps_a_ramp_and_rejects_short_bursts(rng):
    """A series moving steadily comes back as it is, its ends too (the window shrinks
    symmetrically there); bursts of at most ``half_window`` frames inside a run are rejected
    whole (every frame takes a value of the good frames in its window: off by no more than
    the series moves over half the window); a short gap is skipped, a longer one parts the
    series."""
    x = 0.1 * np.arange(120.0) + rng.normal(0.0, 1.0)
    np.testing.assert_allclose(running_median(x, 6), x)
    y = x.copy()
    for start in (20, 52, 84):
        y[start:start + 6] += rng.uniform(2.0, 9.0, 6) * rng.choice([-1, 1])
    assert np.abs(running_median(y, 6) - x).max() <= 0.1 * 6 + 1e-9
    # a burst longer than the half window is not rejected
    z = x.copy()
    z[40:48] += 5.0
    assert np.abs(running_median(z, 6) - x).max() > 1.0
    # a short gap is skipped (each window holds six measured frames a side, so the ramp
    # beside it comes back as it is), a burst beside it is rejected as anywhere else
    g = x.copy()
    g[60:63] = np.nan
    g[63:66] += 7.0
    out = running_median(g, 6, max_gap=3)
    assert np.isnan(out[60:63]).all()
    kept = np.isfinite(g)
    assert np.abs(out[kept] - x[kept]).max() <= 0.1 * (6 + 3) + 1e-9
    # a longer gap parts the series: each side's ends keep their own values
    out = running_median(g, 6, max_gap=2)
    assert out[59] == g[59] and out[63] == g[63]
    np.testing.assert_array_equal(running_median(y, 0), y)


def test_a_body_axis_turned_by_something_joining_it_for_a_few_frames_is_rejected(rng):
    """Twice a wingbeat, for five frames, the measured axis tilts by 6° (two wings overlapping
    beside the body join one view's silhouette) while the hull's voxel count hardly moves:
    the running median before the low-pass takes it out, the low-pass alone only spreads it.
    The body pitches at up to 0.31° a frame (2,500° s⁻¹): a frame whose window holds a burst
    takes a good frame's value up to six frames away, so it may be off by up to 6 × 0.31°."""
    parts, (_, pitch, _, _, _), hinge = _parts(192, rng)
    tilt = Rotation.from_rotvec([0.0, np.radians(6.0), 0.0]).as_matrix()
    phase = np.arange(192) % 32
    hit = np.flatnonzero(((phase >= 4) & (phase < 9)) | ((phase >= 20) & (phase < 25)))
    for i in hit:
        parts[i] = replace(parts[i], axis=tilt @ parts[i].axis)
    inner = slice(8, -8)
    rate = np.abs(np.diff(pitch)).max()
    err = np.abs(track(parts, 8000.0, ReconstructionConfig(), hinges=hinge).pitch - pitch)
    raw = track(parts, 8000.0, ReconstructionConfig(body_median_ms=0.0), hinges=hinge)
    err_raw = np.abs(raw.pitch - pitch)
    assert err[inner].max() < 6 * rate
    assert np.sqrt(np.mean(err[inner] ** 2)) < 0.4 * np.sqrt(np.mean(err_raw[inner] ** 2))
    assert err_raw[inner].max() > np.radians(2.0)


def test_track_flags_parts_measured_or_lost_at_the_edge_of_the_view(rng):
    """Frames measured while a camera's view was cut are ``partial``; a wing not measured
    because too few images held it is ``unseen``, and an ``edge`` frame's parts are all
    ``unseen``; the values stay those of the measured fly."""
    parts, (_, pitch, _, phi, _), hinge = _parts(160, rng)
    n = len(parts)
    partial = np.zeros((n, 3), bool)
    unseen = np.zeros((n, 3), bool)
    partial[40:70] = True                      # a camera's view cut: every part measured
    for i in range(90, 120):                   # the left wing (part a) lost
        parts[i] = replace(parts[i], a=WingPart.missing(parts[i].a.count))
        unseen[i, 1] = True
    for i in range(140, 150):                  # the body in fewer than two full views
        parts[i] = FrameParts.missing()
        unseen[i] = True
    k = track(parts, 8000.0, ReconstructionConfig(max_gap_frames=8), hinges=hinge,
              partial=partial, unseen=unseen)
    q = k.quality
    assert (q["body"][40:70] == "partial").all() and (q["right"][40:70] == "partial").all()
    assert (q["body"][:40] == "measured").all() and (q["body"][70:140] == "measured").all()
    assert (q["left"][90:120] == "unseen").all() and np.isnan(k.wings["left"][0][90:120]).all()
    assert (q["right"][90:120] == "measured").all()
    assert all((q[p][140:150] == "unseen").all() for p in ("body", "left", "right"))
    assert np.isnan(k.pitch[140:150]).all()
    np.testing.assert_allclose(k.pitch[45:65], pitch[45:65], atol=2e-3)
    assert np.max(np.abs(k.wings["right"][0][95:115] - phi[95:115])) < np.radians(0.5)
    with pytest.raises(ValueError, match="partial"):
        track(parts, 8000.0, hinges=hinge, partial=np.zeros((n, 2), bool))
