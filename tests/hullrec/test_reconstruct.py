"""Per-movie fits of the reconstructor (the hinge search, the planform search), and a fly at
the edge of the view: each camera's view, the frame's status, the wings the images hold."""

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from hullrec.config import ReconstructionConfig
from hullrec.reconstruct import _refine_hinge


@pytest.mark.parametrize("peak", [(0.553, 0.251, 0.497), (0.5, -0.237, 0.41)])
def test_hinge_search_finds_a_peak_between_its_steps(rng, peak):
    peak = np.asarray(peak)
    a = rng.normal(size=(3, 3))
    curvature = a @ a.T + 3 * np.eye(3)  # positive definite: one peak, axes not aligned

    def score(h):
        d = h - peak
        return 1.0 - d @ curvature @ d

    start = peak + np.array([0.1, -0.07, 0.05])
    found = _refine_hinge(start, score)
    # the coordinate search alone ends on its 20 µm grid; the quadratic finish gets closer
    assert np.linalg.norm(found - peak) < 0.002


def test_hinge_search_goes_as_far_as_its_score_improves(rng):
    """A start far from the peak (1.1 mm of moves, more than six moves of every step reach) still
    ends on it: the search moves while a move improves the score; ``max_moves`` bounds it."""
    peak = np.array([0.55, 0.35, 0.47])
    a = rng.normal(size=(3, 3))
    curvature = 0.2 * (a @ a.T) + np.eye(3)

    def score(h):
        d = h - peak
        return 1.0 - d @ curvature @ d

    start = np.array([0.18, -0.09, 0.79])
    assert np.abs(peak - start).sum() > 6 * (0.08 + 0.04 + 0.02)
    assert np.linalg.norm(_refine_hinge(start, score) - peak) < 0.002
    short = _refine_hinge(start, score, max_moves=6)
    assert np.linalg.norm(short - peak) > 0.05  # six moves per step fall short


def test_hinge_search_keeps_its_point_when_the_quadratic_is_no_peak():
    # a ridge (no maximum of the quadratic): the coordinate search's end is kept
    def score(h):
        return -abs(h[0] - 0.3)

    found = _refine_hinge(np.array([0.5, 0.2, 0.1]), score)
    assert found[0] == pytest.approx(0.3, abs=0.02)
    np.testing.assert_allclose(found[1:], [0.2, 0.1])


def test_hinges_are_one_point_mirrored(monkeypatch, rng):
    """fit_hinges: one hinge searched for both wings, the right one its mirror image
    through the plane of symmetry; with each wing's score peaking at slightly different
    (mirrored) points, the search lands between them, and each wing's frames are scored at
    its own side's hinge."""
    import hullrec.reconstruct as rec

    left_peak = np.array([0.35, 0.28, 0.22])
    right_peak = np.array([0.33, -0.31, 0.25])
    seen = {"left": [], "right": []}

    def score(recon, items, h, planform, other_hinge=None):
        side = items[0]
        seen[side].append(h.copy())
        assert np.allclose(other_hinge, h * [1, -1, 1])  # the other wing's pixels left out
        peak = left_peak if side == "left" else right_peak
        return 1.0 - float(np.sum((h - peak) ** 2))

    class Recon:
        wing_planform = None

    monkeypatch.setattr(rec, "_wing_score", score)
    wings = {"left": ["left"] * 4, "right": ["right"] * 4}
    start = {"left": left_peak + rng.normal(0, 0.05, 3),
             "right": right_peak + rng.normal(0, 0.05, 3)}
    found = rec.fit_hinges(Recon(), wings, start=start)
    assert np.allclose(found["right"], found["left"] * [1, -1, 1])
    assert np.allclose(found["left"], 0.5 * (left_peak + right_peak * [1, -1, 1]), atol=0.01)
    assert all(h[1] > 0 for h in seen["left"]) and all(h[1] < 0 for h in seen["right"])


def test_planform_search_finds_the_best_fit(monkeypatch):
    """fit_planform: the coarse grid, then the local search, reach the best-fitting planform
    of a known score surface (peak at chord ratio 0.23, leading-edge share 0.13, base
    exponent 0.8, tip exponent 0.35, tip extension 1.17), both wings counted, within the
    search's last steps; the share stays ≤ 0.5 and the exponents within their bounds."""
    import hullrec.reconstruct as rec
    from hullrec.wingfit import Planform

    calls = []
    peak = np.array([0.23, 0.13, 0.8, 0.35, 1.17])

    def score(recon, items, h, planform, extension, free_span=False, other_hinge=None):
        assert free_span  # posed as the frames are
        assert h is None or other_hinge == hinges[{"L": "right", "R": "left"}[h]]
        calls.append((len(items), planform, extension))
        v = np.array([planform.chord_ratio, planform.leading_edge_fraction,
                      planform.base_exponent, planform.tip_exponent, extension])
        return 1.0 - float(np.sum([10, 2, 0.5, 0.5, 5] * (v - peak) ** 2))

    class Recon:  # what the search reads of the reconstructor
        wing_tip_extension = 1.08

    wings = {"left": list(range(8)), "right": list(range(8))}
    monkeypatch.setattr(rec, "_wing_score", score)
    hinges = {"left": "L", "right": "R"}
    grid, ext, _ = rec.fit_planform(Recon(), wings, hinges, steps=())
    assert {n for n, _, _ in calls} == {4, 8}  # the grid on every other frame, then all
    assert (grid.base_exponent, grid.tip_exponent, ext) == (0.5, 0.5, 1.08)  # ellipses
    found, ext, best = rec.fit_planform(Recon(), wings, hinges, start=(grid, ext))
    got = np.array([found.chord_ratio, found.leading_edge_fraction, found.base_exponent,
                    found.tip_exponent, ext])
    assert np.all(np.abs(got - peak) <= [0.02, 0.05, 0.15, 0.15, 0.03])
    assert best == pytest.approx(score(None, [], None, found, ext, free_span=True))
    again, ext2, _ = rec.fit_planform(Recon(), wings, hinges,
                                      start=(Planform(0.4, 0.45, 1.4, 1.4), 1.3))
    assert again.chord_ratio == pytest.approx(found.chord_ratio, abs=0.021)
    assert abs(again.tip_exponent - 0.35) <= 0.15 and abs(ext2 - 1.17) <= 0.03
    assert all(0.0 <= pf.leading_edge_fraction <= 0.5 and 0.2 <= pf.base_exponent <= 1.5
               and 1.0 <= e <= 1.35 for _, pf, e in calls)


def test_wing_score_leaves_out_the_other_wing(monkeypatch):
    """_wing_score poses each sampled wing from the body-fixed hinge and, given the other
    side's hinge, tells the fit where the frame's other wing lies (its hinge in the lab frame
    and its hull's tip), as the per-frame fit does; a frame without the other wing, or a
    call without its hinge, fits the wing alone."""
    import hullrec.reconstruct as rec
    from hullrec.parts import WingPart

    seen = []

    def fit(p, full, dark, hinge, tip, *, other=None, **kw):
        seen.append((hinge, tip, other))
        return tip, [(np.array([0.0, 0.0, 1.0]), 0.5)]

    monkeypatch.setattr(rec, "fit_wing", fit)

    class Recon:
        projections = None
        config = ReconstructionConfig()
        wing_tip_extension = 1.1

    rot = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])  # yawed 90°
    c = np.array([1.0, 2.0, 3.0])
    mine = replace(WingPart.missing(10), tip=np.array([1.0, 4.0, 3.0]))
    theirs = replace(WingPart.missing(10), tip=np.array([1.0, 0.0, 3.0]))
    sil = [SimpleNamespace(full=None, dark=None)]
    items = [(c, rot, mine, sil, theirs), (c, rot, mine, sil, None)]
    h, h_other = np.array([0.5, 0.3, 0.2]), np.array([0.5, -0.3, 0.2])
    assert rec._wing_score(Recon(), items, h, None, other_hinge=h_other) == 0.5
    hinge = c + rot @ h
    np.testing.assert_allclose(seen[0][0], hinge)
    np.testing.assert_allclose(seen[0][1], hinge + 1.1 * (mine.tip - hinge))
    np.testing.assert_allclose(seen[0][2][0], c + rot @ h_other)
    np.testing.assert_allclose(seen[0][2][1], theirs.tip)
    assert seen[1][2] is None
    rec._wing_score(Recon(), items[:1], h, None)
    assert seen[2][2] is None


# --- a fly at the edge of the view -----------------------------------------------------------

BALL = np.array([0.3, -0.2, 0.1])


def _aimed(rig, name, u_at_ball):
    """The rig with camera ``name`` aimed so that the ball's centre projects to column
    ``u_at_ball`` (its principal point moved along u: an exact change of its DLT)."""
    from calibration import Calibration, project

    cams = []
    for c in rig.cameras:
        if c.name == name:
            shift = u_at_ball - project(c.dlt, BALL[None])[0, 0]
            dlt = np.array(c.dlt, float)
            dlt[0:3] += shift * dlt[8:11]
            dlt[3] += shift
            c = replace(c, dlt=dlt)
        cams.append(c)
    return Calibration(tuple(cams))


def _ball_frames(rig, radius=0.5, hide=()):
    """Backlit frames (background 200, ball 40) of a ball at BALL; cameras in ``hide`` see
    the background only."""
    from calibration import project

    ax = np.arange(-radius, radius + 0.01, 0.01)
    g = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1).reshape(-1, 3)
    pts = BALL + g[np.sum(g**2, 1) <= radius**2]
    frames = []
    for cam in rig.cameras:
        f = np.full((cam.height, cam.width), 200, np.uint8)
        uv = np.rint(project(cam.dlt, pts)).astype(int)
        ok = (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
        if cam.name not in hide:
            f[uv[ok, 1], uv[ok, 0]] = 40
        frames.append(f)
    return frames


def _ball_recon(rig):
    from hullrec.carve import projection_matrices
    from hullrec.config import ReconstructionConfig
    from hullrec.reconstruct import FrameReconstructor
    from hullrec.segment import levels_segmenter

    segs = tuple(levels_segmenter(np.full((c.height, c.width), 200, np.float32), 0.3, 0.8,
                                  noise=0.01, floor=0.05, open_px=5) for c in rig.cameras)
    return FrameReconstructor(projections=projection_matrices(rig.dlt), R_up=np.eye(3),
                              segmenters=segs, config=ReconstructionConfig(cube_half_mm=1.0),
                              names=rig.names)


@pytest.mark.parametrize("u_at_ball, hide, status, views", [
    (None, (), "ok", ("full", "full", "full")),
    (511.5, (), "partial", ("cut", "full", "full")),     # xy's right border through the ball
    (560.0, (), "partial", ("out", "full", "full")),     # the ball beyond xy's image
    (None, ("xy",), "no-fly", ("lost", "full", "full")),  # in xy's image, but not seen
])
def test_each_camera_view_and_the_frame_status(rig, u_at_ball, hide, status, views):
    """The body is measured when two cameras hold all of it and no camera lost it; the
    centre is triangulated from the full views only, and the ball carved from all three
    (beyond xy's border by the other two)."""
    from hullrec.reconstruct import locate_fly

    if u_at_ball is not None:
        rig = _aimed(rig, "xy", u_at_ball)
    frames = _ball_frames(rig, hide=hide)
    rec = _ball_recon(rig)
    centre, seen = locate_fly(rec.projections, frames, rec.segmenters)
    assert seen == views
    np.testing.assert_allclose(centre, BALL, atol=0.01)
    r = rec(frames, keep_hull=True)
    assert (r.status, r.views) == (status, views)
    if status == "no-fly":
        assert not np.isfinite(r.parts.centroid).any()
        return
    # a cut ball keeps the half beyond the border (carved by two views: a little fatter)
    np.testing.assert_allclose(r.parts.centroid, BALL, atol=0.03 if status == "partial"
                               else 0.005)
    volume = r.hull.body.sum() * rec.config.voxel_mm ** 3
    assert 4 / 3 * np.pi * 0.5**3 <= volume <= (1.2 if status == "ok" else 1.5) * 16 / 3 * 0.5**3


def test_a_body_cut_by_two_borders_is_not_measured(rig):
    rig = _aimed(_aimed(rig, "xy", 511.5), "xz", 511.5)
    r = _ball_recon(rig)(_ball_frames(rig))
    assert (r.status, r.views) == ("edge", ("cut", "cut", "full"))
    assert not np.isfinite(r.parts.centroid).any()


def _one_wing(rig_recon, tip_dir):
    """Parts of a fly in the lab's axes (x_b = x, z_b = z) with its left wing (part ``a``)
    reaching 2 mm from the hinge along ``tip_dir``, and the movie's hinges."""
    from hullrec.parts import NAN3, FrameParts, WingPart

    hinge = np.array([0.5, 0.3, 0.4])
    tip = BALL + hinge + 2.0 * np.asarray(tip_dir, float)
    a = WingPart(500, tip, np.asarray(tip_dir, float), BALL + hinge, NAN3)
    parts = FrameParts(BALL, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]),
                       np.array([0, 0, 1.0]), True, 5000, 100, a, WingPart.missing())
    return replace(rig_recon, hinges={"left": hinge, "right": hinge * [1, -1, 1]}), parts


@pytest.mark.parametrize("border_mm, views, constrained", [
    (None, ("full", "full", "full"), True),
    (1.2, ("cut", "full", "full"), True),    # xy's border across the wing, its root inside
    (0.2, ("out", "full", "full"), False),   # the border 0.2 mm from the hinge
])
def test_a_wing_is_measured_only_where_the_images_hold_it(rig, border_mm, views,
                                                          constrained):
    from calibration import project
    from hullrec.reconstruct import wing_constrained

    if border_mm is not None:
        # xy's right border crosses the wing border_mm from its hinge (along +x)
        hinge = BALL + np.array([0.5, 0.3, 0.4])
        u = project(rig.cameras[0].dlt, (hinge + np.array([border_mm, 0, 0]))[None])[0, 0]
        u_ball = project(rig.cameras[0].dlt, BALL[None])[0, 0]
        rig = _aimed(rig, "xy", 511.5 - (u - u_ball))
    rec, parts = _one_wing(_ball_recon(rig), [1.0, 0, 0])
    a, b = rec.wing_views(parts)
    assert (a, b) == (views, ())
    assert wing_constrained(a) is constrained
    assert wing_constrained(("full", "full", "cut")) and \
        not wing_constrained(("full", "cut", "cut")) and \
        not wing_constrained(("full", "full", "out"))


@pytest.fixture(scope="module")
def drifting(tmp_path_factory):
    """A tiny generated movie whose fly drifts out of camera xy (``--drift-out xy``), with a
    reconstructor set up from its first frames and the true hinges (no per-movie fit)."""
    import json

    import pandas as pd

    from calibration import read_calibration, to_z_up
    from hullrec.carve import projection_matrices
    from hullrec.config import ReconstructionConfig
    from hullrec.reconstruct import FrameReconstructor
    from hullrec.segment import estimate_background, fit_segmenter, pool_wing_levels
    from pipeline.movies import iter_frames
    from pipeline.sim.generate import GenerateOptions, generate_movie

    out = generate_movie(tmp_path_factory.mktemp("drift") / "m", GenerateOptions(
        scenario="hover", frames=12, seed=3, image_size=(256, 256), movie_format="png",
        pre_ms=0.5, drift_out="xy", drift_mm_per_s=4000.0), progress=False)
    calib = read_calibration(out / "calibration.toml")
    frames = [list(iter_frames(out / n)) for n in calib.names]
    segs = []
    for c in range(3):
        stack = np.stack(frames[c])
        segs.append(fit_segmenter(stack, estimate_background(stack), open_px=7))
    cfg = ReconstructionConfig()
    info = json.loads((out / "truth.json").read_text())
    rec = FrameReconstructor(projections=projection_matrices(to_z_up(calib)[0].dlt),
                             R_up=np.eye(3), segmenters=tuple(pool_wing_levels(segs)),
                             config=cfg, names=calib.names,
                             hinges={k: np.array(v) for k, v in
                                     info["fly_model"]["hinges_body_mm"].items()})
    return rec, frames, pd.read_csv(out / "truth.csv")


def test_a_frame_cut_by_one_border_is_measured_and_its_lost_wings_are_not(drifting):
    """On the drifting movie: in view of all three cameras (ok); cut by xy's border (partial,
    the body still measured where xz and yz hold it); beyond xy's image (partial, the body
    from two views, and neither wing, whose roots xy no longer holds)."""
    from hullrec.angles import body_rotation

    rec, frames, truth = drifting
    for i, status, xy in ((0, "ok", "full"), (6, "partial", "cut"), (11, "partial", "out")):
        r = rec([f[i] for f in frames])
        assert (r.status, r.views) == (status, (xy, "full", "full")), i
        row = truth.iloc[i]
        # (beyond xy's border the body is carved by two views: a little fatter, off-centre)
        error = np.linalg.norm(r.parts.centroid - row[["x_mm", "y_mm", "z_mm"]])
        assert error < (0.01 if status == "ok" else 0.05)
        x_b = body_rotation(*np.radians(row[["body_yaw_deg", "body_pitch_deg",
                                             "body_roll_deg"]].to_numpy(float)))[:, 0]
        assert np.degrees(np.arccos(min(1.0, abs(r.parts.axis @ x_b)))) < 2.0
        held = [v[0] for v in r.wing_views]
        if xy == "out":
            assert held == ["out", "out"]
            assert not np.isfinite(r.parts.a.tip).any() and not np.isfinite(r.parts.b.tip).any()
        if i == 0:
            assert all(len(v) == 3 for v in r.wing_views)
            assert np.isfinite(r.parts.a.tip).all() and np.isfinite(r.parts.b.tip).all()


def test_the_self_check_leaves_out_the_views_that_cut_the_body(drifting):
    """The true pose, projected back, agrees with the silhouettes of the cameras that hold
    the body; a camera whose view is cut or out is not compared (NaN), not scored low."""
    from hullrec.angles import body_rotation
    from hullrec.selfcheck import body_template, check_movie
    from hullrec.track import Kinematics

    rec, frames, truth = drifting
    n = len(truth)
    pos = truth[["x_mm", "y_mm", "z_mm"]].to_numpy()
    body = np.radians(truth[["body_yaw_deg", "body_pitch_deg", "body_roll_deg"]].to_numpy())
    wings = {s: tuple(np.radians(truth[f"{s}_{q}_deg"].to_numpy())
                      for q in ("stroke", "deviation", "pitch")) for s in ("left", "right")}
    kin = Kinematics(position=pos, yaw=body[:, 0], pitch=body[:, 1], roll=body[:, 2],
                     wings=wings, quality={}, counts={}, hinges=rec.hinges,
                     span_mm={"left": 2.5 / 1.08, "right": 2.5 / 1.08}, filled={})
    ok = [0, 1, 2]
    hulls = [rec([f[i] for f in frames], keep_hull=True).hull for i in ok]
    template = body_template([h.points[h.body] for h in hulls], pos[ok],
                             body_rotation(*body[ok].T), rec.config.voxel_mm)
    views = np.array([rec([f[i] for f in frames]).views for i in range(n)])
    compare = views == "full"
    scores = check_movie(rec, lambda i: [f[i] for f in frames], kin, template, views=compare)
    assert np.isnan(scores[~compare]).all() and (~compare[:, 0]).sum() >= 6
    assert np.nanmin(scores[compare]) > 0.8
    everything = check_movie(rec, lambda i: [f[i] for f in frames], kin, template)
    np.testing.assert_array_equal(everything[compare], scores[compare])


def test_span_prediction_is_a_steady_sweep():
    """predict_span turns the last span once more by the turn from the one before; with one
    span it is that span."""
    from hullrec.reconstruct import predict_span

    axis = np.array([0.3, -0.2, 0.9]) / np.linalg.norm([0.3, -0.2, 0.9])
    s0 = np.cross(axis, [1.0, 0, 0])
    s0 /= np.linalg.norm(s0)

    def turn(v, deg):
        a = np.radians(deg)
        return np.cos(a) * v + np.sin(a) * np.cross(axis, v) + (1 - np.cos(a)) * (axis @ v) * axis

    np.testing.assert_allclose(predict_span(turn(s0, 7.0), turn(s0, 15.0)), turn(s0, 23.0),
                               atol=1e-12)
    np.testing.assert_allclose(predict_span(None, s0), s0)
    np.testing.assert_allclose(predict_span(s0, s0), s0)


def test_a_wing_is_fitted_again_from_the_predicted_span(rng):
    """A hull tip 15° off the wing (as at the stroke's reversals) leaves the fit on a wrong
    pose beyond the span search's reach; a hint near the true span (the previous frames')
    finds the wing, which scores best; from a hint far off the better of the two fits is
    kept; the spans read back in body coordinates (wing_spans) are the fitted ones."""
    from calibration.synthetic import lab_rig
    from hullrec.carve import projection_matrices
    from hullrec.config import ReconstructionConfig
    from hullrec.parts import NAN3, FrameParts, WingPart
    from hullrec.reconstruct import FrameReconstructor, wing_spans
    from hullrec.wingfit import Planform

    from .test_wingfit import _silhouettes

    rig = lab_rig(seed=7, size=(400, 400), mm_per_px=0.015)
    p = projection_matrices(rig.dlt)
    planform = Planform(0.3, 0.2, 0.6, 0.7)
    hinge = np.array([0.3, 0.3, 0.2])
    true = np.array([0.2, 0.95, -0.1]) / np.linalg.norm([0.2, 0.95, -0.1])
    e1 = np.cross(true, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    chord = np.cos(0.7) * e1 + np.sin(0.7) * np.cross(true, e1)
    root = hinge - [0.6, 1.1, 0.0]  # the hinge in the lab, the body frame the lab's
    centroid = root - hinge
    full, dark = _silhouettes(p, planform, root, 2.4 * true, chord, (400, 400))
    recon = FrameReconstructor(projections=p, R_up=np.eye(3), segmenters=(),
                               config=ReconstructionConfig(), names=("a", "b", "c"),
                               hinges={"left": hinge, "right": hinge * [1, -1, 1]},
                               planform=planform, tip_extension=1.0)
    # the hull's tip: the true span turned 15° about the chord's normal
    normal = np.cross(true, chord)
    a = np.radians(15.0)
    wrong = np.cos(a) * true + np.sin(a) * np.cross(normal, true)
    wing = WingPart(500, root + 2.4 * wrong, wrong, root, NAN3)
    parts = FrameParts(centroid, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]),
                       np.array([0, 0, 1.0]), False, 1000, 0, wing, WingPart.missing(),
                       symmetry_normal=np.array([0, 1.0, 0]))

    def error(out):
        got = (out.a.tip - root) / np.linalg.norm(out.a.tip - root)
        return np.degrees(np.arccos(np.clip(got @ true, -1, 1))), out.a.score

    plain = recon.fit_wings(parts, full, dark)
    near = np.cos(np.radians(2.0)) * true + np.sin(np.radians(2.0)) * np.cross(normal, true)
    hinted = recon.fit_wings(parts, full, dark, hint={"left": near})
    far = np.cos(-a) * true + np.sin(-a) * np.cross(normal, true)
    far = np.cos(2 * a) * far + np.sin(2 * a) * np.cross(true, far)  # 30° off, elsewhere
    kept = recon.fit_wings(parts, full, dark, hint={"left": far})
    (e_plain, s_plain), (e_hint, s_hint), (_, s_kept) = map(error, (plain, hinted, kept))
    assert e_plain > 8.0 and e_hint < 2.0 and s_hint > max(s_plain, s_kept)
    assert s_kept >= s_plain
    np.testing.assert_allclose(wing_spans(hinted, recon.hinges)["left"],
                               (hinted.a.tip - root) / np.linalg.norm(hinted.a.tip - root))


def test_outlines_agreement_pools_the_wing_pixels_of_every_camera():
    """F1 of the joined outlines against the wing pixels: a model pixel on the body counts
    neither way, a wing pixel outside every outline against it; exact pixel counts."""
    from calibration.synthetic import lab_rig
    from hullrec.carve import projection_matrices
    from hullrec.reconstruct import outlines_agreement
    from hullrec.wingfit import Planform, outline_mask, posed_outline

    rig = lab_rig(seed=3, size=(300, 360), mm_per_px=0.02)
    p = projection_matrices(rig.dlt)
    planform = Planform(0.3, 0.2, 0.6, 0.7)
    a = posed_outline(planform, np.array([-0.2, 0.2, 0.0]), np.array([0.0, 1.0, 0.0]),
                      np.array([1.0, 0.0, 0.0]), 1.5)
    b = a + np.array([0.0, -1.9, 0.4])
    whole = (0, 300, 0, 360)
    ma = [outline_mask(q, a, whole) for q in p]
    mb = [outline_mask(q, b, whole) for q in p]
    full = [x | y for x, y in zip(ma, mb, strict=True)]
    none = [np.zeros_like(x) for x in full]
    got = outlines_agreement(p, full, none, [[a, b], [a], [b, a], [], [a + 5.0]])
    n_a = sum(int(np.count_nonzero(x & ~y)) for x, y in zip(ma, mb, strict=True))
    n_ab = sum(int(np.count_nonzero(x)) for x in full)
    hit = sum(int(np.count_nonzero(x)) for x in ma)
    # [a] alone: its pixels hit, b's own are missed (a's pixels all lie on the fly)
    np.testing.assert_allclose(got, [1.0, 2 * hit / (2 * hit + n_ab - hit), 1.0, 0.0, 0.0])
    assert n_a > 0 and n_ab - hit > 0  # b has pixels of its own: [a] alone misses them
    assert outlines_agreement(p, full, none, []).shape == (0,)
    np.testing.assert_array_equal(outlines_agreement(p, full, none, [[], []]), [0.0, 0.0])
    # b's pixels on the body: no longer wing pixels to miss
    assert outlines_agreement(p, full, mb, [[a]])[0] == pytest.approx(1.0)
    # a model pixel off the fly counts against it
    moved = a + np.array([0.05, 0.0, 0.0])
    assert outlines_agreement(p, ma, none, [[moved]])[0] < 1.0


def test_the_pair_of_wing_fits_agreeing_best_is_kept(monkeypatch):
    """``_choose_fits``: of the four pairs of first and second fits, the one whose
    ``outlines_agreement`` is highest (a tie: the first fits); a second fit kept has its
    scores offset so that its best is the first fit's best; a second fit that found nothing
    is no option."""
    from hullrec import reconstruct
    from hullrec.config import ReconstructionConfig
    from hullrec.reconstruct import FrameReconstructor
    from hullrec.wingfit import Planform

    recon = FrameReconstructor(projections=np.zeros((3, 3, 4)), R_up=np.eye(3), segmenters=(),
                               config=ReconstructionConfig(), names=("a", "b", "c"),
                               hinges={}, planform=Planform(0.3, 0.2, 0.6, 0.7),
                               tip_extension=1.0)
    ends = {"a": (np.zeros(3), np.array([2.0, 0, 0])), "b": (np.zeros(3), np.array([0, 2.0, 0]))}
    c = [np.array(v, float) for v in ([0, 1, 0], [0, 0, 1], [1, 0, 0])]
    first = {"a": (np.array([2.0, 0, 0]), [(c[0], 0.8), (c[1], 0.6)]),
             "b": (np.array([0, 2.0, 0]), [(c[2], 0.7), (c[1], 0.5)])}
    again = {"a": (np.array([2.0, 0.1, 0]), [(c[1], 0.55), (c[0], 0.50)]),
             "b": (np.array([0.1, 2.0, 0]), [(c[1], 0.40), (c[2], 0.30)])}
    posed = recon._posed(ends, first)
    seen = []

    def given(values):
        def agreement(projections, full, dark, candidates):
            seen.append(candidates)
            return np.asarray(values[:len(candidates)], float)
        return agreement

    # options in the order (first, first), (first, again), (again, first), (again, again)
    monkeypatch.setattr(reconstruct, "outlines_agreement", given([0.5, 0.9, 0.1, 0.2]))
    out = recon._choose_fits(None, None, ends, first, posed, again)
    assert out["a"] is first["a"]
    np.testing.assert_allclose(out["b"][0], again["b"][0])
    assert [sc for _, sc in out["b"][1]] == pytest.approx([0.7, 0.6])  # offset by 0.3
    assert all(ch is cg for (ch, _), (cg, _) in zip(out["b"][1], again["b"][1], strict=True))
    second = recon._posed(ends, again)
    np.testing.assert_allclose(seen[-1][1][1], second["b"])
    np.testing.assert_allclose(seen[-1][1][0], posed["a"])
    monkeypatch.setattr(reconstruct, "outlines_agreement", given([0.2, 0.1, 0.7, 0.7]))
    out = recon._choose_fits(None, None, ends, first, posed, again)
    assert out["b"] is first["b"] and out["a"][1][0][1] == pytest.approx(0.8)
    assert out["a"][1][1][1] == pytest.approx(0.75)
    monkeypatch.setattr(reconstruct, "outlines_agreement", given([0.4, 0.4, 0.4, 0.4]))
    out = recon._choose_fits(None, None, ends, first, posed, again)
    assert out["a"] is first["a"] and out["b"] is first["b"]
    # a's second fit found nothing: only (first, first) and (first, again) are options
    seen.clear()
    monkeypatch.setattr(reconstruct, "outlines_agreement", given([0.1, 0.9]))
    out = recon._choose_fits(None, None, ends, first, posed,
                             {"a": (np.array([2.0, 0, 0]), []), "b": again["b"]})
    assert len(seen[-1]) == 2 and out["a"] is first["a"]
    assert out["b"][1][0][1] == pytest.approx(0.7)


def test_wings_whose_models_overlap_are_fitted_again_each_explaining_the_other(monkeypatch):
    """Where the two first fits' posed models overlap in a view, each wing is fitted again
    with the other's posed model (its first fit) explaining its pixels; of the first and
    second fits, the pair whose models together agree best with the silhouettes is kept
    (here the second fits, nearer the truth), a second fit's scores offset to the first
    fit's best (the level the tracking judges a wing by); where they overlap in no view, each
    wing is fitted once. ``outlines_overlap``: an outline
    overlaps itself, not a copy moved well clear of it in every view."""
    from calibration.synthetic import lab_rig
    from hullrec import reconstruct
    from hullrec.carve import projection_matrices
    from hullrec.config import ReconstructionConfig
    from hullrec.parts import NAN3, FrameParts, WingPart
    from hullrec.reconstruct import FrameReconstructor, outlines_agreement, outlines_overlap
    from hullrec.wingfit import Planform, posed_outline

    from .test_wingfit import _silhouettes

    rig = lab_rig(seed=7, size=(400, 400), mm_per_px=0.015)
    p = projection_matrices(rig.dlt)
    planform = Planform(0.3, 0.2, 0.6, 0.7)
    square = posed_outline(planform, np.zeros(3), np.array([1.0, 0, 0]),
                           np.array([0, 1.0, 0]), 1.0)
    assert outlines_overlap(p, square, square)
    assert not outlines_overlap(p, square, square + 3.0)
    hinges = {"left": np.array([0.3, 0.3, 0.2]), "right": np.array([0.3, -0.3, 0.2])}
    recon = FrameReconstructor(projections=p, R_up=np.eye(3), segmenters=(),
                               config=ReconstructionConfig(), names=("a", "b", "c"),
                               hinges=hinges, planform=planform, tip_extension=1.0)
    calls = []
    real = reconstruct.fit_wing

    def spy(*args, **kw):
        out = real(*args, **kw)
        calls.append((kw.get("other_outline"), out))
        return out

    monkeypatch.setattr(reconstruct, "fit_wing", spy)
    centroid = np.array([-0.3, -0.4, 0.1])
    for spans, together in ((([0.9, 0.3, 0.1], [0.9, -0.3, 0.1]), True),
                            (([-0.5, 0.6, 0.6], [0.5, -0.6, -0.6]), False)):
        masks = []
        for side, span in zip(("left", "right"), spans, strict=True):
            s = np.asarray(span) / np.linalg.norm(span)
            e1 = np.cross(s, [0.0, 0.0, 1.0])
            masks.append(_silhouettes(p, planform, centroid + hinges[side], 2.0 * s,
                                      e1 / np.linalg.norm(e1), (400, 400)))
        full = [a | b for a, b in zip(masks[0][0], masks[1][0], strict=True)]
        tips = [centroid + hinges[side] + 2.0 * np.asarray(span) / np.linalg.norm(span)
                for side, span in zip(("left", "right"), spans, strict=True)]
        parts = FrameParts(centroid, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]),
                           np.array([0, 0, 1.0]), False, 1000, 0,
                           *(WingPart(500, t, (t - centroid) / np.linalg.norm(t - centroid),
                                      centroid, NAN3) for t in tips),
                           symmetry_normal=np.array([0, 1.0, 0]))
        calls.clear()
        out = recon.fit_wings(parts, full, masks[0][1])
        first = calls[:2]
        assert all(o is None for o, _ in first)
        posed = [posed_outline(planform, centroid + hinges[side], (m - centroid - hinges[side])
                               / np.linalg.norm(m - centroid - hinges[side]), f[0][0],
                               float(np.linalg.norm(m - centroid - hinges[side])))
                 for side, (_, (m, f)) in zip(("left", "right"), first, strict=True)]
        assert outlines_overlap(p, *posed) == together
        if together:
            assert len(calls) == 4
            np.testing.assert_allclose(calls[2][0], posed[1])
            np.testing.assert_allclose(calls[3][0], posed[0])
            ends = {key: (centroid + hinges[side], None)
                    for key, side in (("a", "left"), ("b", "right"))}
            again = recon._posed(ends, {"a": calls[2][1], "b": calls[3][1]})
            second = {"left": again["a"], "right": again["b"]}
            first_posed = dict(zip(("left", "right"), posed, strict=True))
            pairs = [(x, y) for x in (0, 1) for y in (0, 1)]
            agree = outlines_agreement(
                p, full, masks[0][1],
                [[(first_posed, second)[x]["left"], (first_posed, second)[y]["right"]]
                 for x, y in pairs])
            choice = pairs[int(np.argmax(agree))]
            assert choice == (1, 1)  # the second fits of this scene: nearer the truth
            for got, before, again, side, which in ((out.a, first[0], calls[2], "left",
                                                     choice[0]),
                                                    (out.b, first[1], calls[3], "right",
                                                     choice[1])):
                (m1, f1), (m2, f2) = before[1], again[1]
                assert np.isfinite(m1).all()
                if not which:
                    np.testing.assert_allclose(got.chord, f1[0][0])
                    assert got.score == f1[0][1] and got.alt_score == f1[1][1]
                    continue
                h = centroid + hinges[side]
                np.testing.assert_allclose(got.chord, f2[0][0])
                np.testing.assert_allclose(got.tip - h, (m2 - h) * 2.0 / np.linalg.norm(m2 - h))
                # the first fit's level, the second fit's differences
                assert got.score == pytest.approx(f1[0][1], abs=1e-12)
                assert got.score - got.alt_score == pytest.approx(f2[0][1] - f2[1][1],
                                                                  abs=1e-12)
            # the chosen chords are, together, nearer the truth than the first fits'
            errors = []
            for chords in ((out.a.chord, out.b.chord), (first[0][1][1][0][0],
                                                         first[1][1][1][0][0])):
                err = 0.0
                for c, span in zip(chords, spans, strict=True):
                    e1 = np.cross(np.asarray(span) / np.linalg.norm(span), [0.0, 0.0, 1.0])
                    err += np.degrees(np.arccos(min(1.0, abs(c @ e1) / np.linalg.norm(e1))))
                errors.append(err)
            assert errors[0] < errors[1] - 5.0
        else:
            assert len(calls) == 2
            np.testing.assert_allclose(out.a.chord, first[0][1][1][0][0])
