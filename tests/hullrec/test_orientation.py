"""Roll, head and tail without assumptions about the fly: the wings' plane of symmetry, the
hinges' readings, the pin check, continuity that one bad frame cannot turn."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hullrec.parts import NAN3, FrameParts, WingPart, symmetry_normal
from hullrec.reconstruct import (
    _FLIPS,
    SHORT_WING,
    _best_reading,
    _short_wings,
    check_pin,
    flip_parts,
    folded_lines,
    orient_frames,
    stroke_plane_normal,
)
from hullrec.track import _orient_axes


def _wing_cloud(rng, n=800):
    """A flat wing-like cloud on the +y side (mm), with some thickness."""
    r = rng.uniform(0.2, 2.5, n)
    w = rng.uniform(-0.35, 0.2, n) * np.sin(np.pi * r / 2.5)
    return np.column_stack([0.3 + 0.4 * r * 0.3 + w * 0.5, 0.25 + r,
                            0.4 + 0.3 * r + w * 0.8]) + rng.normal(0, 0.02, (n, 3))


@pytest.mark.parametrize("seed", range(4))
def test_symmetry_normal_finds_the_sagittal_plane(seed):
    rng = np.random.default_rng(seed)
    left = _wing_cloud(rng)
    right = left * [1, -1, 1]
    rot = Rotation.random(random_state=seed).as_matrix()
    pts = np.concatenate([left, right]) @ rot.T
    axis, normal = rot[:, 0], rot[:, 1]
    found = symmetry_normal(pts, axis)
    assert np.degrees(np.arccos(min(1.0, abs(found @ normal)))) < 1.0
    assert abs(found @ axis) < 1e-9
    assert np.isnan(symmetry_normal(pts[:5], axis)).all()


@pytest.mark.parametrize("seed", range(4))
def test_symmetry_normal_not_the_plane_the_wings_lie_in(seed):
    """Two wings swept back into one plane through the axis (a V, as behind the body after
    the back reversal) are mirror images through that plane too: the sagittal plane is the
    one that takes each wing onto the other, not each onto itself."""
    rng = np.random.default_rng(seed)
    n = 600
    tilt = rng.uniform(-0.1, 0.1)  # each wing a little out of the frontal plane
    r = rng.uniform(0.2, 2.5, n)
    w = rng.uniform(-0.4, 0.2, n) * np.sin(np.pi * r / 2.5)
    sweep = np.radians(rng.uniform(35.0, 60.0))  # each wing's angle from the axis
    # in the V's plane (x along the axis, y' across it): the wing's span and its chord
    span = np.column_stack([-np.cos(sweep), np.sin(sweep)])
    chord = np.column_stack([np.sin(sweep), np.cos(sweep)])
    inplane = 0.3 * np.array([0.3, 1.0]) + r[:, None] * span + w[:, None] * chord
    left = np.column_stack([inplane[:, 0], inplane[:, 1] * np.cos(tilt),
                            inplane[:, 1] * np.sin(tilt)])
    # a hull's thickness, and a right wing a few degrees further along its stroke
    right = (left * [1, -1, 1]) @ Rotation.from_euler("z", rng.uniform(3.0, 6.0),
                                                      degrees=True).as_matrix().T
    left += rng.normal(0, 0.04, left.shape)
    right += rng.normal(0, 0.04, right.shape)
    rot = Rotation.random(random_state=seed).as_matrix()
    pts = np.concatenate([left, right]) @ rot.T
    found = symmetry_normal(pts, rot[:, 0])
    assert np.degrees(np.arccos(min(1.0, abs(found @ rot[:, 1])))) < 2.0


def _parts(rot, centroid, hinge, tips, pin=False):
    """Frame parts whose wings are lines from the hinge pair to ``tips`` (body coords)."""
    wings = []
    for side, tip in zip((1, -1), tips, strict=True):
        h = hinge * [1, side, 1]
        t = centroid + rot @ tip
        axis = rot @ (tip - h) / np.linalg.norm(tip - h)
        wings.append(WingPart(100, t, axis, centroid + rot @ h, NAN3))
    return FrameParts(centroid, rot[:, 0], rot[:, 1], rot[:, 2], pin, 1000, 0, *wings,
                      symmetry_normal=rot[:, 1])


def test_orient_frames_undoes_any_reading(rng):
    hinge = np.array([0.5, 0.3, 0.45])
    parts, truth = [], []
    for _ in range(30):
        rot = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
        phi = rng.uniform(0.3, 2.8)
        span = 2.5 * np.array([np.cos(phi) * 0.7, np.sin(phi), -0.7 * np.cos(phi) + 0.2])
        tip = hinge + span
        p = _parts(rot, rng.normal(0, 1, 3), hinge, (tip, tip * [1, -1, 1]))
        flip = _FLIPS[int(rng.integers(4))]
        parts.append(flip_parts(p, *flip))
        truth.append(flip)
    flips, h, agree = orient_frames(parts)
    assert flips == truth  # each frame read back as it was drawn
    np.testing.assert_allclose(h, hinge, atol=1e-6)
    assert agree == 1.0


def test_the_stroke_plane_reads_the_reversals(rng):
    """At the stroke's reversals (both wings well ahead of the body or behind it) a hull's
    wing line can pass nearer to the hinge of the frame turned over than to its own: read by
    the lines alone such frames come out upside down. Their tips, turned over, lie far
    from the stroke plane the other frames' tips span, and with that plane every frame is
    read back as drawn."""
    hinge = np.array([0.3, 0.25, 0.3])
    forward = np.array([1.0, 0.0, 1.0]) / np.sqrt(2)  # the stroke plane: forward-up, lateral
    lateral = np.array([0.0, 1.0, 0.0])
    parts, truth, reversal = [], [], []
    for k in range(40):
        phi = np.radians(rng.uniform(-65, 65))  # 0: wing straight out to the side
        span = 2.4 * (np.sin(phi) * forward + np.cos(phi) * lateral)
        tip = hinge + span + rng.normal(0, 0.03, 3)
        p = _parts(np.eye(3), np.zeros(3), hinge, (tip, tip * [1, -1, 1]))
        if abs(np.degrees(phi)) > 50:  # the line passes nearer the turned-over hinge
            wings = []
            for w in (p.a, p.b):
                side = 1 if w.tip[1] > 0 else -1
                h_own, h_turned = hinge * [1, side, 1], hinge * [1, side, -1]
                through = h_own + 0.65 * (h_turned - h_own)
                axis = (w.tip - through) / np.linalg.norm(w.tip - through)
                wings.append(replace(w, axis=axis))
            p = replace(p, a=wings[0], b=wings[1])
            reversal.append(k)
        rot = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
        p = replace(p, centroid=rot @ p.centroid, axis=rot @ p.axis, sag_normal=rot @ p.sag_normal,
                    dorsal=rot @ p.dorsal, symmetry_normal=rot @ p.symmetry_normal,
                    a=replace(p.a, tip=rot @ p.a.tip, axis=rot @ p.a.axis, root=rot @ p.a.root),
                    b=replace(p.b, tip=rot @ p.b.tip, axis=rot @ p.b.axis, root=rot @ p.b.root))
        flip = _FLIPS[int(rng.integers(4))]
        parts.append(flip_parts(p, *flip))
        truth.append(flip)
    assert len(reversal) >= 6
    # the lines alone, even at the true hinge, turn the reversal frames over
    lines_only = [_best_reading(hinge, folded_lines(flip_parts(p, *f)), False)
                  for p, f in zip(parts, truth, strict=True)]
    assert sum(r != (1, 1) for r in lines_only) >= len(reversal) // 2
    flips, h, agree = orient_frames(parts)
    assert flips == truth and agree == 1.0
    np.testing.assert_allclose(h, hinge, atol=0.1)
    tips = np.array([t for p, f in zip(parts, truth, strict=True)
                     for t, _ in folded_lines(flip_parts(p, *f))])
    normal = stroke_plane_normal(tips, hinge)
    assert abs(normal @ np.cross(forward, lateral)) > 0.99
    assert stroke_plane_normal(tips[:4], hinge) is None  # too few
    line = hinge + np.outer(np.linspace(0.5, 2.5, 9), lateral)
    assert stroke_plane_normal(line, hinge) is None  # tips along one line span no plane


def test_a_wing_short_of_the_others_reach_is_left_out(rng):
    """A wing whose hull tip lies well inside the others' reach from the hinge (folded
    against the body: its line can read the frame back to front) is marked missing; the
    others, and frames without one, are left as they were (the same objects)."""
    hinge = np.array([0.4, 0.3, 0.3])
    parts = []
    for k in range(20):
        rot = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
        phi = rng.uniform(-1.0, 1.0)
        tips = []
        for side in (1, -1):
            reach = 2.4 if (k, side) not in ((3, 1), (8, -1), (8, 1)) else 0.6
            tips.append(hinge * [1, side, 1] + reach * np.array([np.sin(phi), side * np.cos(phi),
                                                                 0.0]))
        parts.append(_parts(rot, rng.normal(0, 1, 3), hinge, tips))
    out = _short_wings(parts, hinge)
    for k, (p, q) in enumerate(zip(parts, out, strict=True)):
        if k in (3, 8):
            gone = [key for key in ("a", "b") if not np.isfinite(getattr(q, key).tip).all()]
            assert gone == (["a"] if k == 3 else ["a", "b"])
        else:
            assert q is p
    assert 0.6 / 2.4 < SHORT_WING
    assert _short_wings(parts, np.full(3, np.nan)) == parts


def test_a_leg_is_not_taken_for_a_pin():
    rot = np.eye(3)
    hinge = np.array([0.5, 0.3, 0.45])
    tip = hinge + np.array([0.0, 2.5, 0.0])
    good = _parts(rot, np.zeros(3), hinge, (tip, tip * [1, -1, 1]), pin=True)
    tilted = Rotation.from_rotvec([np.radians(35), 0, 0]).as_matrix()
    leg = FrameParts(good.centroid, good.axis, tilted[:, 1], tilted[:, 2], True, 1000, 30,
                     good.a, good.b, symmetry_normal=rot[:, 1])
    assert check_pin([good] * 10)["used"]
    res = check_pin([leg] * 10)
    assert not res["used"] and "not a pin" in res["reason"] and res["angle_deg"] == 35.0
    # a pin seen in too few frames is not used either
    unseen = replace(good, pin_found=False)
    res = check_pin([good] * 2 + [unseen] * 10)
    assert not res["used"] and res["found_share"] == pytest.approx(2 / 12, abs=1e-3)


def test_continuity_survives_a_bad_frame(rng):
    n = 60
    t = np.linspace(0, 1, n)
    axis = np.column_stack([np.cos(t), np.sin(t), 0.1 * t])
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    raw = axis * rng.choice([-1, 1], n)[:, None]
    # frames 20 and 21 measured 100° and 170° off: a chain of neighbours would turn there
    for i, deg in ((20, 100), (21, 170)):
        r = Rotation.from_rotvec(np.radians(deg) * np.array([0, 0, 1.0])).as_matrix()
        raw[i] = r @ axis[i]
    vote = np.ones(n) * np.sign(np.sum(raw * axis, 1))
    out = _orient_axes(raw, vote, max_gap=8)
    good = np.r_[0:20, 22:n]
    assert np.all(np.sum(out[good] * axis[good], 1) > 0.99)


def test_a_pin_fixes_the_dorsal_side(rng):
    """With a pin in the frames the readings never turn the dorsal side over, even when the
    wings alone would prefer it (here: hinges a little below the centroid)."""
    hinge = np.array([0.5, 0.3, -0.05])
    parts = []
    for _ in range(12):
        rot = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
        phi = rng.uniform(0.3, 2.8)
        tip = hinge + 2.5 * np.array([np.cos(phi) * 0.7, np.sin(phi), -0.7 * np.cos(phi)])
        tip = tip + rng.normal(0, 0.05, 3)
        p = _parts(rot, np.zeros(3), hinge, (tip, tip * [1, -1, 1]), pin=True)
        parts.append(flip_parts(p, int(rng.choice([-1, 1])), 1))
    flips, _h, _ = orient_frames(parts)
    assert all(sz == 1 for _sx, sz in flips)


def test_a_leg_under_the_thorax_is_not_taken_for_a_pin(rng):
    """A thin dark part in the plane of symmetry but on the side away from the hinges
    (a leg near the midline) is no pin: taken as dorsal it puts the hinges below the
    centroid."""
    hinge = np.array([0.5, 0.3, 0.45])
    parts = []
    for _ in range(12):
        rot = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
        phi = rng.uniform(0.3, 2.8)
        tip = hinge + 2.5 * np.array([np.cos(phi) * 0.7, np.sin(phi), -0.7 * np.cos(phi)])
        parts.append(_parts(rot, np.zeros(3), hinge, (tip, tip * [1, -1, 1]), pin=True))
    res = check_pin(parts)
    assert res["used"] and res["hinge_dorsal_mm"] == pytest.approx(0.45, abs=1e-3)
    # the "pin" on the ventral side: each frame's dorsal direction as the pin gives it
    ventral = [flip_parts(p, 1, -1) for p in parts]
    res = check_pin(ventral)
    assert not res["used"] and "ventral" in res["reason"]
    assert res["hinge_dorsal_mm"] == pytest.approx(-0.45, abs=1e-3)
