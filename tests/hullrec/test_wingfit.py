"""The wing model's planform and the fit of a wing's rotation to silhouettes."""

import cv2
import numpy as np
import pytest

from calibration.synthetic import lab_rig
from hullrec.carve import projection_matrices
from hullrec.wingfit import Planform, fit_chord


def test_the_planform_profile_and_outline():
    """An ellipse at exponents 0.5 and 0.5; the widest chord is the chord ratio whatever the
    exponents, where u = a / (a + b); the outline's area is the profile's integral."""
    u = np.linspace(0.0, 1.0, 201)
    np.testing.assert_allclose(Planform().profile(u), 2 * np.sqrt(u * (1 - u)), atol=1e-12)
    pointed = Planform(0.3, 0.25, 0.6, 0.9)
    assert pointed.profile(0.6 / 1.5) == pytest.approx(1.0)
    assert np.all(pointed.profile(u) <= 1.0 + 1e-12)
    assert pointed.profile(u)[-5:].max() < Planform().profile(u)[-5:].max()  # a sharper tip
    out = pointed.outline(2.0, n=400)
    x, y = out[:, 0], out[:, 1]
    area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    r = np.linspace(0, 2.0, 4001)
    expected = np.trapezoid(0.3 * 2.0 * pointed.profile(r / 2.0), r)
    assert area == pytest.approx(expected, rel=1e-3)
    # the share ahead of the span axis
    lead = out[:400, 1] / (out[:400, 1] - out[400:][::-1, 1] + 1e-300)
    np.testing.assert_allclose(lead[1:-1], 0.25, atol=1e-9)
    for bad in ((0.3, 0.2, 0.0, 0.5), (0.0, 0.2, 0.5, 0.5), (0.3, 1.5, 0.5, 0.5),
                (float("nan"), 0.2, 0.5, 0.5)):
        with pytest.raises(ValueError, match="planform"):
            Planform(*bad)


def _silhouettes(p, planform, root, span, chord, shape):
    """Fly and body masks of a flat wing of ``planform`` (no body), one per camera."""
    out = planform.outline(float(np.linalg.norm(span)), n=200)
    s = span / np.linalg.norm(span)
    pts = root + out[:, :1] * s + out[:, 1:] * chord
    full, dark = [], []
    for pc in p:
        h = pts @ pc[:, :3].T + pc[:, 3]
        uv = np.round(h[:, :2] / h[:, 2:]).astype(np.int32)
        m = np.zeros(shape, np.uint8)
        cv2.fillPoly(m, [uv.reshape(-1, 1, 2)], 1)
        full.append(m)
        dark.append(np.zeros(shape, np.uint8))
    return full, dark


@pytest.mark.parametrize("planform", [Planform(0.3, 0.25, 0.6, 0.9),
                                      Planform(0.25, 0.15, 0.35, 0.4)])
def test_the_fit_finds_the_rotation_of_a_non_elliptical_wing(planform, rng):
    """A pointed (or blunt) wing turned about its span, seen at 15 µm per pixel: the fit with
    its own planform finds the chord within 2.5°, and scores better than with an ellipse of
    the same widest chord and share."""
    rig = lab_rig(seed=7, size=(400, 400), mm_per_px=0.015)
    p = projection_matrices(rig.dlt)
    span = 2.4 * np.array([0.3, 0.9, 0.2]) / np.linalg.norm([0.3, 0.9, 0.2])
    root = np.array([0.04, 0.06, 0.08]) - span / 2
    s = span / np.linalg.norm(span)
    for psi in rng.uniform(0, 2 * np.pi, 3):
        e1 = np.cross(s, [0.0, 0.0, 1.0])
        e1 /= np.linalg.norm(e1)
        chord = np.cos(psi) * e1 + np.sin(psi) * np.cross(s, e1)
        full, dark = _silhouettes(p, planform, root, span, chord, (400, 400))
        found, score = fit_chord(p, full, dark, root, root + span, planform=planform)
        err = np.degrees(np.arccos(np.clip(found @ chord, -1, 1)))
        assert err < 2.5
        _, ellipse = fit_chord(p, full, dark, root, root + span,
                               planform=Planform(planform.chord_ratio,
                                                 planform.leading_edge_fraction))
        assert score > ellipse


def test_candidates_are_distinct_wing_planes(rng):
    """The runner-up handed to the tracking is another wing plane: two refined peaks that
    ended on one plane (or on a chord and its reverse, one wing pitch once read) count once,
    and the next distinct candidate takes the second place."""
    from hullrec.wingfit import _distinct

    s = np.array([0.0, 1.0, 0.0])
    a = np.array([1.0, 0.0, 0.0])
    turned = np.array([np.cos(0.1), 0.0, np.sin(0.1)])    # 5.7° from a
    reverse = -np.array([np.cos(0.05), 0.0, np.sin(0.05)])  # a reversed, 2.9° off
    other = np.array([np.cos(1.2), 0.0, np.sin(1.2)])       # 69° from a
    assert abs(np.dot(s, other)) < 1e-12
    cands = [(turned, 0.79), (other, 0.6), (a, 0.8), (reverse, 0.78)]
    order = rng.permutation(len(cands))
    got = _distinct([cands[i] for i in order], 2, 20.0)
    assert [sc for _, sc in got] == [0.8, 0.6]
    assert len(_distinct([(a, 0.8), (turned, 0.7)], 2, 20.0)) == 1


def test_the_other_wings_posed_model_explains_its_pixels(rng):
    """Pixels inside the projection of the other wing's posed model are left out of this
    wing's fit: with the other wing in the views, two and a half chords beside this one (out
    of reach of any of its rotations, and no rule by distance), the fit with the other's
    outline is the fit without the other wing at all, to rounding; without it the other
    wing's pixels count as missed. ``posed_outline`` is the planform's outline in the frame
    of hinge, span and chord. (The other wing's outline, ``cover``, is a little wider than
    the drawn wing, so that its rasterised edge is inside.)"""
    from hullrec.reconstruct import outlines_overlap
    from hullrec.wingfit import fit_wing, posed_outline

    rig = lab_rig(seed=3, size=(400, 400), mm_per_px=0.015)
    p = projection_matrices(rig.dlt)
    plan = Planform(0.3, 0.2, 0.6, 0.7)
    s = np.array([0.2, 0.95, 0.25]) / np.linalg.norm([0.2, 0.95, 0.25])
    e1 = np.cross(s, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(s, e1)
    length = 2.2
    root = np.array([-0.2, -1.0, -0.2])
    outline = posed_outline(plan, root, s, e1, length, n=30)
    np.testing.assert_allclose((outline - root) @ s, plan.outline(length, 30)[:, 0], atol=1e-12)
    np.testing.assert_allclose((outline - root) @ e1, plan.outline(length, 30)[:, 1],
                               atol=1e-12)
    np.testing.assert_allclose((outline - root) @ e2, 0.0, atol=1e-12)
    # where any rotation of this wing reaches, in any view
    reach = [posed_outline(Planform(0.7, 0.5), root - 0.05 * s, s, np.cos(a) * e1 + np.sin(a) * e2,
                           length + 0.1) for a in np.linspace(0, np.pi, 12, endpoint=False)]
    psi, chi, start = rng.uniform(0, 2 * np.pi, 3)  # the wings' turns, where to look
    chord = np.cos(psi) * e1 + np.sin(psi) * e2
    theirs = np.cos(chi) * e1 + np.sin(chi) * e2
    for turn in start + np.linspace(0, 2 * np.pi, 24, endpoint=False):
        away = np.cos(turn) * e1 + np.sin(turn) * e2
        other_root = root + 2.5 * plan.chord_ratio * length * away + 0.3 * s
        cover = posed_outline(Planform(0.45, 0.3, 0.3, 0.3), other_root - 0.1 * s, s,
                              theirs, 0.6 * length + 0.2)
        if not any(outlines_overlap(p, cover, r) for r in reach):
            break  # beside this wing in every view
    else:
        raise AssertionError("no place beside the wing in every view")
    mine = _silhouettes(p, plan, root, length * s, chord, (400, 400))
    other = _silhouettes(p, plan, other_root, 0.6 * length * s, theirs, (400, 400))
    full = [a | b for a, b in zip(mine[0], other[0], strict=True)]
    fit = dict(planform=plan, max_shift_mm=0.0)
    _, alone = fit_wing(p, *mine, root, root + length * s, **fit)
    _, explained = fit_wing(p, full, mine[1], root, root + length * s,
                            other_outline=cover, **fit)
    _, missed = fit_wing(p, full, mine[1], root, root + length * s, **fit)
    assert np.degrees(np.arccos(np.clip(alone[0][0] @ chord, -1, 1))) < 3.0
    np.testing.assert_allclose(explained[0][0], alone[0][0], atol=1e-9)
    assert explained[0][1] == pytest.approx(alone[0][1], abs=1e-9)
    assert missed[0][1] < alone[0][1] - 1e-3


def test_an_outline_is_filled_on_a_window_where_it_projects():
    """``outline_mask``: a square seen by a pinhole camera fills the pixels whose centres it
    covers, on any window (cut where the window ends); an outline with a point not finite,
    or on both sides of the camera's focal plane, does not project (None)."""
    from hullrec.reconstruct import outlines_overlap
    from hullrec.wingfit import outline_mask

    p = np.array([[100.0, 0, 50, 0], [0, 100.0, 40, 0], [0, 0, 1.0, 0]])  # z forward
    square = np.array([[0.0, 0, 10], [0.5, 0, 10], [0.5, 0.3, 10], [0.0, 0.3, 10]])
    mask = outline_mask(p, square, (0, 100, 0, 100))
    # the square spans columns 50 to 55 and rows 40 to 43 (pixel centres on its edges count)
    assert mask.sum() == 6 * 4 and mask[40:44, 50:56].all()
    part = outline_mask(p, square, (42, 60, 53, 70))
    assert part.shape == (18, 17)
    np.testing.assert_array_equal(part, mask[42:60, 53:70])
    assert outline_mask(p, np.vstack([square, [np.nan, 0, 10]]), (0, 100, 0, 100)) is None
    assert outline_mask(p, np.vstack([square, [0.0, 0, -10]]), (0, 100, 0, 100)) is None
    assert outlines_overlap(p[None], square, square + np.array([0.4, 0.2, 0]))
    assert not outlines_overlap(p[None], square, square + np.array([0.6, 0, 0]))
    assert not outlines_overlap(p[None], square, np.full((4, 3), np.nan))


def _view_f1_numpy(value, m, corner, disk, ax1, ax2, off, pts, table, ahead, behind):
    """One view's weighted F1 and weight, written as whole-array numpy (the compiled loop's
    reference): precision of the sample points clear of the body, recall of ``pts``."""
    last = len(table) - 1
    q = (m + off - corner)[:, None, :] + disk[None, :, :1] * ax1[:, None, :] + \
        disk[None, :, 1:] * ax2[:, None, :]
    h, w = value.shape
    col = np.clip(np.rint(q[..., 0]).astype(int), 0, w - 1)
    row = np.clip(np.rint(q[..., 1]).astype(int), 0, h - 1)
    v = value[row, col]
    clear = np.sum(v >= 0, axis=1)
    prec = np.sum(v > 0, axis=1) / np.maximum(clear, 1)
    weight = clear / v.shape[1]
    if pts.shape[0] < 5:
        return weight * prec, weight
    px, py = pts[None, :, 0] - off[:, :1], pts[None, :, 1] - off[:, 1:]
    det = ax1[:, 0] * ax2[:, 1] - ax1[:, 1] * ax2[:, 0]
    det = np.where(np.abs(det) < 1e-9, 1e-9, det)[:, None]
    x = (ax2[:, 1:] * px - ax2[:, :1] * py) / det
    y = (ax1[:, :1] * py - ax1[:, 1:] * px) / det
    y = y / np.where(y > 0, ahead, behind)
    i = np.rint((x + 1) * (0.5 * last)).astype(int)
    g = np.where((i >= 0) & (i <= last), table[np.clip(i, 0, last)], 0.0)
    rec = np.mean(np.abs(y) <= g, axis=1)
    return weight * 2 * prec * rec / np.maximum(prec + rec, 1e-9), weight


@pytest.mark.parametrize("n_pts", [0, 4, 300])
def test_the_compiled_view_score_is_numpys_to_the_bit(rng, n_pts):
    """The wing fit's compiled scoring loop gives the whole-array numpy expressions' scores
    exactly, candidates reaching beyond the window and the planform's ends included."""
    from hullrec.wingfit import _add_view, _disk

    value = rng.choice([-1.0, 0.0, 1.0], size=(37, 52), p=[0.2, 0.5, 0.3])
    m, corner = np.array([30.3, 20.7]), np.array([3.0, 1.0])
    disk, table = _disk(128) * [1.0, 0.6], Planform(0.3, 0.3, 0.6, 0.9).profile(
        np.linspace(0, 1, 513))
    k = 40
    ax1 = rng.normal(0, 15, (k, 2))
    ax2 = rng.normal(0, 4, (k, 2))
    ax2[0] = ax1[0] * 1e-12  # a degenerate candidate: the determinant's floor
    off = rng.normal(0, 12, (k, 2))
    pts = rng.normal(0, 12, (n_pts, 2))
    total, weights = np.full(k, 0.25), np.full(k, 0.5)  # it adds to what is there
    _add_view(total, weights, value, m, corner, disk, ax1, ax2, off, pts, table, 0.6, 1.4)
    f1, weight = _view_f1_numpy(value, m, corner, disk, ax1, ax2, off, pts, table, 0.6, 1.4)
    np.testing.assert_array_equal(total, 0.25 + f1)
    np.testing.assert_array_equal(weights, 0.5 + weight)
    assert 0 < np.count_nonzero(f1) < k or n_pts < 5  # neither trivially all nor nothing


def test_without_a_writable_cache_the_loop_is_compiled_in_each_process(monkeypatch):
    """numba refuses ``cache=True`` where no cache folder can be written (a read-only
    install without a home folder): the decorator then compiles without a cache."""
    import numba

    from hullrec import wingfit

    real = numba.njit

    def njit(*args, cache=False, **kw):
        if cache:
            raise RuntimeError("cannot cache function 'f': no locator available for file")
        return real(*args, **kw)

    monkeypatch.setattr(numba, "njit", njit)

    @wingfit._compiled(nogil=True)
    def twice(x):
        return 2 * x

    assert twice(21) == 42
