"""Background, contrast levels and silhouettes on synthetic backlit images with exact masks."""

import cv2
import numpy as np
import pytest

from hullrec.segment import (
    BackgroundError,
    body_rim,
    estimate_background,
    fit_segmenter,
    levels_segmenter,
    pin_pixels,
    pool_wing_levels,
    remove_legs,
    restore_compact,
    segment,
)


def _scene(rng, n=40, h=120, w=160, still=False):
    """A vignetted background; a dark body that moves (or not) and a translucent wing."""
    yy, xx = np.mgrid[0:h, 0:w]
    bg = 200 * (1 - 0.25 * (((xx - w / 2) / w) ** 2 + ((yy - h / 2) / h) ** 2)) + 0.05 * xx
    frames, bodies, wings = [], [], []
    for k in range(n):
        cx = 60 if still else 40 + k
        body = ((xx - cx) / 14) ** 2 + ((yy - 60) / 7) ** 2 <= 1
        ang = 2 * np.pi * k / 9
        wx, wy = cx + 20 * np.cos(ang), 60 + 20 * np.sin(ang)
        wing = (((xx - wx) / 12) ** 2 + ((yy - wy) / 4) ** 2 <= 1) & ~body
        img = bg * np.where(body, 0.12, np.where(wing, 0.55, 1.0))
        img = img + rng.normal(0, 1.5, img.shape)
        frames.append(np.clip(img, 0, 255).astype(np.uint8))
        bodies.append(body)
        wings.append(wing)
    return np.array(frames), bg, np.array(bodies), np.array(wings)


def test_background_is_the_bright_side_of_each_pixel(rng):
    frames, bg, _, _ = _scene(rng)
    est = estimate_background(frames)
    assert np.median(np.abs(est - bg)) < 2.5


def test_background_under_a_fly_that_never_leaves(rng):
    frames, bg, bodies, _ = _scene(rng, still=True)
    est = estimate_background(frames)
    covered = bodies.all(0)
    assert covered.sum() > 100
    # the closing restores the smooth illumination under the body to within a few percent
    assert np.max(np.abs(est[covered] - bg[covered]) / bg[covered]) < 0.05


def test_levels_and_silhouettes(rng):
    frames, _bg, bodies, wings = _scene(rng)
    seg = fit_segmenter(frames, estimate_background(frames), open_px=3)
    assert seg.wing_contrast == pytest.approx(0.45, abs=0.05)
    assert seg.body_contrast == pytest.approx(0.88, abs=0.04)
    assert seg.full_contrast < seg.wing_contrast < seg.dark_contrast < seg.body_contrast
    s = segment(frames[7], seg)
    fly = bodies[7] | wings[7]
    assert np.mean(s.full.astype(bool) != fly) < 0.003       # edge pixels at most
    assert np.mean(s.dark.astype(bool) != bodies[7]) < 0.003  # no wing in the dark mask
    assert s.body.sum() <= s.dark.sum() <= s.full.sum()


def test_gain_follows_flicker(rng):
    frames, _bg, bodies, wings = _scene(rng)
    seg = fit_segmenter(frames, estimate_background(frames), open_px=3)
    dim = (frames[5].astype(float) * 0.85).astype(np.uint8)  # lights 15 % darker
    s = segment(dim, seg)
    assert np.mean(s.full.astype(bool) != (bodies[5] | wings[5])) < 0.003


def test_pin_is_opened_out_of_the_body(rng):
    frames, _bg, _bodies, _ = _scene(rng, n=12)
    img = frames[3].copy()
    cv2.line(img, (50, 60), (50, 20), 20, 2)  # a thin dark pin sticking out of the body
    seg = fit_segmenter(frames, estimate_background(frames), open_px=7)
    s = segment(img, seg)
    assert s.dark[25:45, 49:52].all()
    assert not s.body[25:45, :].any()


def test_no_fly_is_a_clear_error(rng):
    flat = np.full((10, 50, 60), 180, np.uint8) + rng.integers(0, 3, (10, 50, 60)).astype(np.uint8)
    with pytest.raises(BackgroundError, match="cam9: no fly in view"):
        fit_segmenter(flat, estimate_background(flat), open_px=3, name="cam9")


def test_legs_leave_the_silhouettes_but_the_pin_stays(rng):
    frames, _, _, _ = _scene(rng, n=12)
    img = frames[3].copy()
    cv2.line(img, (50, 60), (50, 18), 20, 3)   # the pin: thick and long
    cv2.line(img, (50, 65), (62, 100), 20, 1)  # a leg: thin and shorter
    seg = fit_segmenter(frames, estimate_background(frames), open_px=7)
    s = segment(img, seg)
    assert s.dark[85:100, 55:66].any()         # the leg is dark before
    out = remove_legs(s, margin_px=3)
    assert not out.full[85:100, 55:66].any()   # and gone after, from both masks
    assert not out.dark[85:100, 55:66].any()
    assert out.dark[22:40, 49:52].all()        # the pin is kept
    # and its pixels are remembered for the pin direction (not found again)
    assert len(out.pin) > 60 and np.all(np.abs(out.pin[:, 0] - 50) <= 2)
    np.testing.assert_array_equal(pin_pixels(out, margin_px=3), out.pin)
    np.testing.assert_array_equal(pin_pixels(s, margin_px=3), out.pin)
    np.testing.assert_array_equal(out.body, s.body)
    # the body's rim (a blurred body has one) stays, within what is left of the fly
    soft = remove_legs(segment(cv2.GaussianBlur(img, (0, 0), 0.8), seg), margin_px=3)
    assert soft.rim is not None and soft.rim.sum() > 20
    assert not (soft.rim & (1 - soft.full)).any()


def test_the_rim_runs_along_the_body_not_the_pin(rng):
    """A blurred pin has an outline past half the body's contrast too, next to the dark pin
    and to the background: it is no body, and the carve must not count it as body."""
    frames, _, _, _ = _scene(rng, n=12)
    img = frames[3].copy()
    cv2.line(img, (50, 60), (50, 14), 20, 2)
    img = cv2.GaussianBlur(img, (0, 0), 0.8)
    seg = fit_segmenter(frames, estimate_background(frames), open_px=7)
    s = segment(img, seg)
    assert s.dark[20:40, 49:52].any() and not s.body[20:40, :].any()  # a pin, opened out
    outline = body_rim(s.dark, s.full, (img < seg.gain(img) * seg._edge).astype(np.uint8))
    assert outline[20:40, :].any()          # the pin has an outline of its own
    assert s.rim is not None and s.rim.any() and not s.rim[20:40, :].any()


def _cluttered(rng, n=40, h=120, w=160):
    """The moving fly of :func:`_scene` beside static clutter: a black tether reaching in
    from the border to near the fly's path, and a faint dust speck on its path."""
    frames, bg, bodies, wings = _scene(rng, n=n, h=h, w=w)
    yy, xx = np.mgrid[0:h, 0:w]
    tether = (np.abs(yy - 0.6 * xx - 10) < 2.5) & (xx < 45)   # from the left border
    dust = ((xx - 62) ** 2 + (yy - 60) ** 2) <= 9              # 20 % darker, on the path
    clutter = np.where(tether, 0.02, np.where(dust, 0.8, 1.0))
    noisy = np.clip(frames.astype(float) * clutter + rng.normal(0, 0.3, frames.shape), 0, 255)
    return noisy.astype(np.uint8), bg * clutter, bodies, wings, tether, dust


def test_static_clutter_stays_in_the_background(rng):
    frames, bg, bodies, wings, tether, dust = _cluttered(rng)
    est = estimate_background(frames)
    # the tether and the dust are kept as they are, not filled in as if the fly hid them
    assert np.median(np.abs(est[dust] - bg[dust]) / bg[dust]) < 0.05
    assert np.median(est[tether]) < 0.1 * np.median(est)
    seg = fit_segmenter(frames, est, open_px=3)
    assert seg.unknown is not None and seg.unknown[tether].all()
    assert seg.body_contrast == pytest.approx(0.88, abs=0.04)  # the tether is not the body
    for k in (5, 20, 35):
        s = segment(frames[k], seg)
        fly = bodies[k] | wings[k]
        assert not (s.full.astype(bool) & tether).any()  # never a silhouette
        assert np.mean(s.full.astype(bool)[~tether] != fly[~tether]) < 0.004
        # for carving, unknown pixels are no evidence against the fly
        assert s.carving("full")[tether].all()


def _side_view(rng, n=40, h=120, w=160, noise=0.0):
    """A side view: the two wings mostly over each other (darker than one), a sliver of
    single wing, a body, and anti-aliased (partly covered) edges everywhere; noise-free by
    default, as a clean render."""
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    frames = []
    for k in range(n):
        cx = 50 + k
        body = np.clip(7.5 - np.hypot((xx - cx) / 2, yy - 60), 0, 1)  # soft-edged
        t = 1.0 - 0.88 * body
        for dx in (0.0, 3.0):  # two wings, one slightly behind the other
            ang = 2 * np.pi * k / 7
            wx, wy = cx + 18 * np.cos(ang) + dx, 60 + 18 * np.sin(ang)
            wing = np.clip(5.5 - np.hypot((xx - wx) / 2.5, yy - wy), 0, 1)
            t *= 1.0 - 0.45 * wing
        img = 200 * t + rng.normal(0, noise, t.shape)
        frames.append(np.clip(np.rint(img), 0, 255).astype(np.uint8))
    return np.array(frames)


def test_wing_level_survives_overlap_and_edges(rng):
    """Issue: short clean movies looked fine but were not (the wing level was pulled down
    by partly covered edge pixels, overlapping wings entered the dark silhouette)."""
    side = _side_view(rng)
    seg_side = fit_segmenter(side, estimate_background(side), open_px=3)
    frames, _bg, _bodies, _wings = _scene(rng)
    seg = fit_segmenter(frames, estimate_background(frames), open_px=3)
    assert seg.wing_contrast == pytest.approx(0.45, abs=0.03)
    pooled = pool_wing_levels([seg, seg_side, seg])
    assert pooled[1].wing_contrast == pytest.approx(0.45, abs=0.03)
    overlap = 1 - 0.55**2
    for s in pooled:
        # two wings over each other stay out of the dark silhouette, the body is in it
        assert overlap < s.dark_contrast < 0.88
        assert s.full_contrast == pytest.approx(0.5 * s.wing_contrast, abs=1e-9)


def test_a_small_head_stays_body_while_the_pin_does_not():
    """A head about as wide as the opening disk, on a narrow neck, is put back after the
    opening; the pin (a bar as thick as the head's radius, far longer) is not."""
    h, w = 120, 160
    yy, xx = np.mgrid[0:h, 0:w]
    thorax = ((xx - 70) / 16) ** 2 + ((yy - 60) / 9) ** 2 <= 1
    head = (xx - 93) ** 2 + (yy - 60) ** 2 <= 3.6 ** 2
    neck = (np.abs(yy - 60) <= 1) & (xx >= 84) & (xx <= 90)
    pin = np.zeros((h, w), np.uint8)
    cv2.line(pin, (68, 52), (60, 12), 1, 3)
    dark = (thorax | head | neck | pin.astype(bool)).astype(np.uint8)
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (9, 9))
    opened = cv2.morphologyEx(dark, cv2.MORPH_OPEN, disk)
    assert not opened[head].any()  # the opening alone loses the head
    body = restore_compact(dark, opened, 9)
    assert body[head].all()
    assert not body[15:40, 55:70].any()  # the pin stays out
    assert (body >= opened).all() and (body <= dark).all()


def test_a_head_apart_from_the_thorax_stays_body():
    """A head that the dark silhouette shows apart from the thorax (a pale neck: a gap of two
    pixels) is body, as it is where the views show it joined; a compact dark blob farther
    off than half the opening disk is not."""
    h, w = 120, 160
    yy, xx = np.mgrid[0:h, 0:w]
    thorax = ((xx - 70) / 16) ** 2 + ((yy - 60) / 9) ** 2 <= 1
    head = (xx - 91) ** 2 + (yy - 60) ** 2 <= 3.6 ** 2   # 1.4 px clear of the thorax
    blob = (xx - 70) ** 2 + (yy - 84) ** 2 <= 3.6 ** 2   # 11 px below it
    dark = (thorax | head | blob).astype(np.uint8)
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (9, 9))
    opened = cv2.morphologyEx(dark, cv2.MORPH_OPEN, disk)
    assert not opened[head].any()
    body = restore_compact(dark, opened, 9)
    assert body[head].all()
    assert not body[blob].any()


def test_a_compact_piece_touching_at_a_corner_goes_back():
    """With the smallest opening disk (3 px) a compact piece that meets the opened body only
    at a corner still goes back (the reach is at least the 3 × 3 square)."""
    opened = np.zeros((40, 40), np.uint8)
    opened[10:20, 10:20] = 1
    piece = np.zeros_like(opened)
    piece[20:25, 20:25] = 1                  # diagonal neighbour of the corner (19, 19)
    body = restore_compact(opened | piece, opened, 3)
    assert body[piece > 0].all()


def test_the_body_rim_is_its_outline_not_a_wing_root():
    """The rim is the ring of pixels between the dark silhouette and the background; where a
    wing joins the body the wing's pixels border wing, not background, and stay out."""
    h, w = 80, 120
    yy, xx = np.mgrid[0:h, 0:w]
    body = ((xx - 50) / 20) ** 2 + ((yy - 40) / 10) ** 2 <= 1
    core = ((xx - 50) / 19) ** 2 + ((yy - 40) / 9) ** 2 <= 1       # the body less its rim
    wing = (np.abs(yy - 40) <= 4) & (xx > 60) & (xx < 110) & ~body
    full = (body | wing).astype(np.uint8)
    edge = full.copy()                      # wing and rim both past half the body's contrast
    rim = body_rim(core.astype(np.uint8), full, edge)
    assert not (rim & core).any()
    grown = core | rim.astype(bool)
    assert grown[body].mean() > 0.98        # the outline is back
    assert np.sum(rim.astype(bool) & wing) <= 4  # the wing's root stays out but for its corners
    assert not (rim.astype(bool) & wing & (xx > 72)).any()


def test_a_blurred_small_body_keeps_its_outline(rng):
    """A small body (12 px across), blurred and beside a wing as dark as half the body, is
    carved to within 10 % of its area (the side the wing joins keeps no rim); the level
    alone (two wings over each other must stay below it), which the 2D measures keep to,
    loses a fifth or more."""
    h, w = 80, 120
    yy, xx = np.mgrid[0:h, 0:w]
    body = ((xx - 50) / 14) ** 2 + ((yy - 40) / 6) ** 2 <= 1
    wing = (((xx - 80) / 18) ** 2 + ((yy - 40) / 4) ** 2 <= 1) & ~body
    t = np.where(body, 0.08, np.where(wing, 0.45, 1.0))
    bg = np.full((h, w), 200.0)
    img = cv2.GaussianBlur(bg * t, (0, 0), 0.8) + rng.normal(0, 1.0, (h, w))
    frame = np.clip(img, 0, 255).astype(np.uint8)
    seg = levels_segmenter(bg.astype(np.float32), 0.55, 0.92, noise=0.005, floor=0.04,
                           open_px=3)
    sil = segment(frame, seg)
    assert sil.dark.sum() < 0.8 * body.sum()  # the level alone
    carved = sil.carving("dark")
    assert abs(int(carved.sum()) - int(body.sum())) <= 0.10 * body.sum()
    assert (sil.carving("body") == carved).all()  # no pin here: body and dark alike
    assert not (carved.astype(bool) & ~cv2.dilate(body.astype(np.uint8),
                                                  np.ones((3, 3), np.uint8)).astype(bool)).any()
    assert (carved.astype(bool) & wing & (xx > 70)).sum() == 0
    assert (sil.carving("full") == sil.full).all()


def test_a_pin_darker_than_the_body_does_not_set_the_body_level(rng):
    """A thick steel pin (transmission 0.05) on a translucent body (0.3) makes a peak of its
    own above the body's; the body level is still the body's, so the body is dark."""
    h, w = 120, 160
    yy, xx = np.mgrid[0:h, 0:w]
    frames, bodies = [], []
    for k in range(30):
        cx = 50 + k
        body = ((xx - cx) / 16) ** 2 + ((yy - 65) / 9) ** 2 <= 1
        pin = np.zeros((h, w), np.uint8)
        cv2.line(pin, (cx, 60), (cx - 12, 8), 1, 5)
        ang = 2 * np.pi * k / 9
        wing = (((xx - cx - 22 * np.cos(ang)) / 13) ** 2
                + ((yy - 65 - 22 * np.sin(ang)) / 4) ** 2 <= 1) & ~body
        t = np.where(pin > 0, 0.05, np.where(body, 0.3, np.where(wing, 0.55, 1.0)))
        frames.append(np.clip(200 * t + rng.normal(0, 1.5, t.shape), 0, 255).astype(np.uint8))
        bodies.append(body)
    frames = np.array(frames)
    seg = fit_segmenter(frames, estimate_background(frames), open_px=7)
    assert seg.body_contrast == pytest.approx(0.7, abs=0.04)
    s = segment(frames[10], seg)
    assert s.dark[bodies[10]].mean() > 0.98
