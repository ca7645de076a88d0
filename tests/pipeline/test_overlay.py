"""``hullrec overlay``: geometry (a projected point lands on its pixel), drawing, ranking, the
video read back, the contact sheet, and its errors.

The fast tests use the first 16 frames of the bundled (generated) sample movie with its exact
truth written as a processed movie's outputs (``truth_outputs``, tests/pipeline/conftest.py),
so the fitted fly is the rendered one; the
sample as ``hullrec process`` made it is used by the slow test (and by ``process --overlay``).
"""

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from calibration import project, read_calibration, to_z_up
from hullrec.angles import body_rotation
from hullrec.carve import projection_matrices
from hullrec.config import ReconstructionConfig
from hullrec.wingfit import Planform
from pipeline import process, source
from pipeline.cli import cli
from pipeline.errors import InputError
from pipeline.fitted import Pose, WingModel, frame_pose, read_fitted_movie
from pipeline.movies import VideoReader
from pipeline.overlay import (
    AGREE_COLOURS,
    COLOURS,
    HEADER_PX,
    agreement_image,
    compose_frame,
    draw_view,
    fly_geometry,
    rank_frames,
    reader_indices,
    to_canvas,
    write_overlay,
)

SAMPLE = Path(__file__).resolve().parents[2] / "sample_data" / "pitch-up"
CAMS = ("xy", "xz", "yz")
N = 16


@pytest.fixture(autouse=True)
def _few_template_frames(request, monkeypatch):
    """The body template from 4 frames instead of 48 (speed), except in the slow test, which
    must reproduce the self-check."""
    if request.node.get_closest_marker("slow") is None:
        monkeypatch.setattr(process, "TEMPLATE_FRAMES", 4)


def _rig():
    calib = read_calibration(SAMPLE / "calibration.toml")
    level, r_up = to_z_up(calib)
    return calib, projection_matrices(level.dlt), r_up


def test_a_projected_point_lands_on_its_pixel():
    """A dark pixel put where the calibration projects a 3D point (in the calibration's own
    frame) is where the overlay draws that point, as the fly's head, in every camera and at
    any enlargement."""
    calib, proj, r_up = _rig()
    head_lab = np.array([0.3, -0.2, 0.4])
    rot = body_rotation(0.6, 0.5, 0.2)  # the body axis seen from the side in every camera
    pose = Pose(frame=0, position=head_lab - rot[:, 0], rotation=rot, wings={})
    model = WingModel(hinges={}, spans={}, planform=Planform())
    # (tail = head: no body axis line runs out of the head's disk to skew its centre)
    geo = fly_geometry(pose, model, proj, (1.0, 1.0))
    uv_cal = project(calib.dlt, (r_up.T @ head_lab)[None])[:, 0]  # (n_cams, 2)
    for c, cam in enumerate(calib.cameras):
        np.testing.assert_allclose(geo[c].head, uv_cal[c], atol=1e-9)
        img = np.full((cam.height, cam.width), 200, np.uint8)
        u, v = np.rint(uv_cal[c]).astype(int)
        img[v, u] = 0
        for scale in (1, 3):
            plain = draw_view(img, None, scale=scale)
            dark = np.argwhere(plain.max(axis=2) < 30)[:, ::-1]  # (x, y) of the enlarged pixel
            drawn = draw_view(img, geo[c], scale=scale).astype(int)
            # how red (not the yellow centroid cross, R - G <= 25): anti-aliased edges weigh
            # in partly, so the centre is sub-pixel
            weight = np.clip(drawn[..., 2] - drawn[..., 1] - 40, 0, None).astype(float)
            y, x = np.indices(weight.shape)
            centre = np.array([(x * weight).sum(), (y * weight).sum()]) / weight.sum()
            # on the dark pixel, and exactly where the projection is
            assert np.all(np.abs(centre - dark.mean(axis=0)) <= scale / 2 + 0.1)
            np.testing.assert_allclose(centre, to_canvas(uv_cal[c], scale), atol=0.25)


def test_the_true_centroid_lands_on_the_body_in_the_generated_movie(truth_outputs):
    """The sample's true body centroid, posed through the outputs' files and the lab frame,
    falls on the fly's dark body in every camera, and each wing model's span axis on the
    fly."""
    out, movie = truth_outputs
    fitted = read_fitted_movie(out)
    _, proj, _ = _rig()
    for row in (0, 7, 15):
        pose = frame_pose(fitted.table, row)
        geo = fly_geometry(pose, fitted.model, proj, (-1.2, 1.2))
        for c, cam in enumerate(CAMS):
            with VideoReader(movie / f"{cam}.avi") as r:
                img = r.read(row).astype(float)
            bg = np.median(img)
            u, v = np.rint(geo[c].centroid).astype(int)
            assert img[v, u] < 0.5 * bg  # the body is the darkest part
            for outline in geo[c].wings.values():
                hinge, tip = outline[0], outline[len(outline) // 2 - 1]
                tu, tv = np.rint(hinge + 0.8 * (tip - hinge)).astype(int)  # on the span axis
                assert img[tv, tu] < 0.75 * bg  # a wing (or the body behind it)


def test_the_sheet_windows_are_centred_where_the_self_check_centred_them(truth_outputs):
    """A frame the per-frame pass reconstructed (``ok``): about the fly located in it, as
    the silhouettes the self-check kept; any other: about its fitted position."""
    from hullrec.reconstruct import locate_fly
    from pipeline.overlay import window_centre

    out, _ = truth_outputs
    fitted = read_fitted_movie(out)
    with source.open_source(fitted) as src:
        recon = source.source_reconstructor(fitted, src)
        images = src.read(3)
    pos = frame_pose(fitted.table, 3).position
    located, views = locate_fly(recon.projections, images, recon.segmenters)
    assert set(views) == {"full"} and 0 < np.linalg.norm(located - pos) < 0.5
    for status in ("ok", "partial"):
        np.testing.assert_array_equal(window_centre(recon, images, status, pos), located)
    for status in ("no-body", "edge", None):
        np.testing.assert_array_equal(window_centre(recon, images, status, pos), pos)


def test_reader_indices_take_either_numbering():
    np.testing.assert_array_equal(reader_indices(np.arange(5), 0, 5), np.arange(5))
    np.testing.assert_array_equal(reader_indices(np.arange(-3, 2), -3, 5), np.arange(5))
    np.testing.assert_array_equal(reader_indices(np.arange(5), -3, 5), np.arange(5))
    with pytest.raises(ValueError, match="neither 0 nor"):
        reader_indices(np.arange(2, 7), -3, 5)
    with pytest.raises(ValueError, match="rows for a movie"):
        reader_indices(np.arange(4), 0, 5)
    with pytest.raises(ValueError, match="consecutive"):
        reader_indices(np.array([0, 1, 3, 4, 5]), 0, 5)


def test_rank_frames_by_fit_score_then_by_flags():
    t = pd.DataFrame({"frame": np.arange(5), "x_mm": [0, 0, np.nan, 0, 0], "y_mm": 0.0,
                      "z_mm": 0.0, "fit_score": [0.9, 0.6, 0.1, np.nan, 0.7],
                      "body_quality": "measured",
                      "left_quality": ["measured", "measured", "missing", "filled", "suspect"],
                      "right_quality": "measured",
                      "status": ["ok", "ok", "no-fly", "ok", "ok"]})
    rows, how = rank_frames(t)
    assert how == "fit_score" and rows.tolist() == [1, 4, 0]
    rows, how = rank_frames(t.drop(columns="fit_score"))
    assert how == "flags" and rows.tolist() == [4, 3, 0, 1]


def test_agreement_colours():
    img = np.full((4, 6), 100, np.uint8)
    s = np.array([[1, 1, 0], [0, 0, 0]], np.uint8)
    m = np.array([[0, 1, 1], [0, 0, 0]], np.uint8)
    rgb = agreement_image(img, s, m, (1, 3, 2, 5), alpha=1.0)
    assert rgb.shape == (2, 3, 3)
    np.testing.assert_allclose(rgb[0, 0], AGREE_COLOURS["silhouette"])
    np.testing.assert_allclose(rgb[0, 1], AGREE_COLOURS["both"])
    np.testing.assert_allclose(rgb[0, 2], AGREE_COLOURS["model"])
    np.testing.assert_allclose(rgb[1, 0], 100 / 255)


def test_compose_frame_is_even_and_holds_the_views():
    views = [np.full((81, 101, 3), k + 1, np.uint8) for k in range(3)]
    f = compose_frame(views, [("frame 3", COLOURS["text"]), ("\nbody measured", (0, 0, 255))])
    assert f.shape[0] % 2 == 0 and f.shape[1] % 2 == 0
    assert f.shape[1] >= 3 * 101 + 4 and f.shape[0] == HEADER_PX + 81 + 1
    for k in range(3):  # each view in place, after the 2 px gaps
        x0 = k * (101 + 2)
        assert np.all(f[HEADER_PX:HEADER_PX + 81, x0:x0 + 101] == k + 1)
    assert f[:HEADER_PX].max() > 200  # the header's text


def test_overlay_video_reads_back_and_the_sheet_ranks_by_flags(truth_outputs):
    out, _ = truth_outputs
    res = write_overlay(out, frames=(2, 14), every=3, scale=2, worst=3)
    assert res.ranking == "flags"  # the table has no fit_score
    assert res.sheet_frames[:2] == (9, 5)  # suspect, then filled
    cap = cv2.VideoCapture(str(res.video))
    try:
        assert cap.isOpened()
        frames = []
        while True:
            ok, f = cap.read()
            if not ok:
                break
            frames.append(f)
    finally:
        cap.release()
    assert len(frames) == res.frames == 4  # frames 2, 5, 8, 11
    h, w = frames[0].shape[:2]
    assert (w, h) == (3 * 320 + 4, HEADER_PX + 320)
    png = cv2.imread(str(res.sheet))
    assert png is not None and png.shape[0] > 200
    assert not list(out.glob(".overlay*"))  # no temporary file left


def test_overlay_avi_and_fit_score_ranking(truth_outputs, tmp_path):
    out, _ = truth_outputs
    copy = tmp_path / "movie"
    shutil.copytree(out, copy)
    t = pd.read_csv(copy / "kinematics.csv")
    t["fit_score"] = np.linspace(0.9, 0.5, len(t))
    t.to_csv(copy / "kinematics.csv", index=False)
    res = write_overlay(copy, fmt="avi", frames=(None, 3), worst=2)
    assert res.video.name == "overlay.avi" and res.ranking == "fit_score"
    assert res.sheet_frames == (N - 1, N - 2)
    cap = cv2.VideoCapture(str(res.video))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 3
    cap.release()


def test_the_measured_planform_and_tip_extension_are_read(truth_outputs, tmp_path):
    """reconstruction.json's wing_planform (exponents and tip extension) sets the model;
    older outputs without them give an ellipse and the settings' extension; a planform that
    is no planform is a clear error."""
    out, _ = truth_outputs
    cfg = ReconstructionConfig()
    old = read_fitted_movie(out).model
    assert old.planform == Planform(cfg.chord_ratio, cfg.leading_edge_fraction)
    assert old.spans["left"] == pytest.approx(2.5)  # tip_extension x the recorded span
    copy = tmp_path / "movie"
    shutil.copytree(out, copy)
    info = json.loads((copy / "reconstruction.json").read_text())
    info["wing_planform"] = {"chord_ratio": 0.3, "leading_edge_fraction": 0.25,
                             "base_exponent": 0.6, "tip_exponent": 0.9,
                             "tip_extension": 1.2}
    (copy / "reconstruction.json").write_text(json.dumps(info))
    model = read_fitted_movie(copy).model
    assert model.planform == Planform(0.3, 0.25, 0.6, 0.9) and model.tip_extension == 1.2
    assert model.spans["left"] == pytest.approx(1.2 * 2.5 / cfg.tip_extension)
    info["wing_planform"]["tip_exponent"] = -1.0
    (copy / "reconstruction.json").write_text(json.dumps(info))
    with pytest.raises(InputError, match="wing planform"):
        read_fitted_movie(copy)


def test_a_moved_movie_is_a_clear_error(truth_outputs, tmp_path):
    out, movie = truth_outputs
    copy = tmp_path / "movie"
    shutil.copytree(out, copy)
    info = json.loads((copy / "reconstruction.json").read_text())
    info["movie"] = str(tmp_path / "gone")
    (copy / "reconstruction.json").write_text(json.dumps(info))
    with pytest.raises(InputError, match=r"gone: the movie of .* is not there"):
        write_overlay(copy)
    r = CliRunner().invoke(cli, ["overlay", str(copy)])
    assert r.exit_code == 1 and "--movie" in r.output and "Traceback" not in r.output
    # --movie finds it again
    r = CliRunner().invoke(cli, ["overlay", str(copy), "--movie", str(movie), "--frames",
                                 "0:2", "--worst", "1"])
    assert r.exit_code == 0, r.output
    assert "overlay.mp4 (2 frames)" in r.output
    # a table that is not this movie's
    t = pd.read_csv(copy / "kinematics.csv").iloc[:10]
    t.to_csv(copy / "kinematics.csv", index=False)
    r = CliRunner().invoke(cli, ["overlay", str(copy), "--movie", str(movie)])
    assert r.exit_code == 1 and "does not match" in r.output


def test_an_empty_body_template_is_a_clear_error(truth_outputs, tmp_path):
    """As for ``hullrec export-mesh``: a template without voxels is a one-line error (no
    default body axis drawn), and nothing is written."""
    from pipeline.fitted import TEMPLATE_FILE, BodyTemplate, write_body_template

    out, _ = truth_outputs
    copy = tmp_path / "movie"
    shutil.copytree(out, copy, ignore=shutil.ignore_patterns("overlay*"))
    write_body_template(copy / TEMPLATE_FILE, BodyTemplate(np.empty((0, 3)), 0.05))
    with pytest.raises(InputError, match=r"body_template\.npz: the body template is empty"):
        write_overlay(copy, frames=(0, 2), worst=1)
    r = CliRunner().invoke(cli, ["overlay", str(copy)])
    assert r.exit_code == 1 and "Traceback" not in r.output
    assert "the body template is empty" in r.output
    assert not list(copy.glob("*overlay*"))


def test_a_relative_record_of_older_outputs_is_found_from_another_folder(truth_outputs,
                                                                        tmp_path, monkeypatch):
    """Outputs made when ``reconstruction.json`` recorded the paths as given (``hullrec
    process movie -o out`` in PROJECT): from another folder the movie is found above
    OUT/MOVIE (not mistaken for OUT/MOVIE, which bears its name), and the overlay drawn."""
    from pipeline.source import find_recorded

    out, movie = truth_outputs
    project = tmp_path / "project"
    shutil.copytree(movie, project / "movie")
    copy = project / "out" / "movie"
    shutil.copytree(out, copy, ignore=shutil.ignore_patterns("overlay*"))
    info = json.loads((copy / "reconstruction.json").read_text())
    info.update(movie="movie", calibration="movie/calibration.toml")
    (copy / "reconstruction.json").write_text(json.dumps(info))
    (copy / "overlay.mp4").write_bytes(b"")  # a movie file: OUT/MOVIE looks like a movie
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert find_recorded("movie", copy, is_dir=True) == project / "movie"
    assert find_recorded("movie/calibration.toml", copy, is_dir=False) == \
        project / "movie" / "calibration.toml"
    assert find_recorded(str(movie), copy, is_dir=True) == movie  # absolute: as it is
    assert find_recorded("nowhere", copy, is_dir=True) == Path("nowhere")
    res = write_overlay(copy, frames=(0, 2), worst=1)
    assert res.frames == 2 and res.video.is_file()
    monkeypatch.chdir(project)  # from where it was processed: the current folder first
    assert find_recorded("movie", copy, is_dir=True) == Path.cwd() / "movie"


def test_process_overlay_draws_a_missing_overlay(truth_outputs, tmp_path):
    """``hullrec process --overlay`` on a movie whose outputs are current: skipped, and its
    missing overlay drawn; a failing overlay fails no movie."""
    from pipeline.batch import process_one
    from pipeline.moviedir import open_movie
    from pipeline.process import input_key

    out, movie = truth_outputs
    root = tmp_path / "out"
    copy = root / movie.name
    shutil.copytree(out, copy, ignore=shutil.ignore_patterns("overlay*"))
    info = json.loads((copy / "reconstruction.json").read_text())
    cfg = ReconstructionConfig(background_frames=8)
    info["settings"] = cfg.to_dict()
    with open_movie(movie) as m:
        info["input_key"] = input_key(m, cfg)
    (copy / "reconstruction.json").write_text(json.dumps(info))
    for f in ("wingbeats.csv", "summary.json", "report.png"):
        (copy / f).write_text("beat\n" if f.endswith(".csv") else "{}")
    res = process_one(movie, root, config=cfg, overlay=True)
    assert res.status == "skipped" and res.message.endswith("; overlay written")
    assert (copy / "overlay.mp4").is_file() and (copy / "overlay.png").is_file()
    res = process_one(movie, root, config=cfg, overlay=True)  # there already: left alone
    assert "overlay" not in res.message
    (copy / "overlay.png").unlink()
    t = pd.read_csv(copy / "kinematics.csv")
    t.iloc[:4].to_csv(copy / "kinematics.csv", index=False)
    res = process_one(movie, root, config=cfg, overlay=True)
    assert res.status == "skipped" and res.message.endswith("overlay not written (InputError)")


@pytest.mark.slow
def test_overlay_of_the_processed_sample(sample_outputs):
    """On the sample as processed: the contact sheet shows the frames of lowest
    ``fit_score``, and its panels score what ``fit_score`` measured (the same silhouettes
    and model, made again from the recorded levels)."""
    res = write_overlay(sample_outputs.movie, frames=(0, 8), worst=4)
    table = pd.read_csv(sample_outputs.movie / "kinematics.csv")
    worst = table.sort_values("fit_score", kind="stable").frame.iloc[:4].tolist()
    assert list(res.sheet_frames) == worst
    fits = table.set_index("frame").loc[worst, [f"fit_{c}" for c in CAMS]].to_numpy()
    np.testing.assert_allclose(np.array(res.sheet_scores), fits, atol=0.002)
