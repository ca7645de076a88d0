"""``pipeline.source``: the movie of a processed output opened again as ``hullrec process``
opened it, cameras cropped by ``--max-frame-mismatch`` included.

The movie is the 16-frame copy of the sample of ``truth_outputs`` (tests/pipeline/conftest.py)
rewritten as 8-bit ``.cine`` files numbered -4..11 from the trigger, the first camera (``xy``)
holding two extra frames before them and ``yz`` one after: frame ``i`` of the movie is then
``xy``'s image ``i + 2``. Its outputs are those of ``truth_outputs`` with the frame numbers
and cropping ``hullrec process --max-frame-mismatch 2`` records.
"""

import json
import logging
import shutil

import numpy as np
import pandas as pd
import pytest

from pipeline import process
from pipeline.cinefile import CineInfo, write_cine
from pipeline.errors import InputError
from pipeline.fitted import read_fitted_movie
from pipeline.moviedir import open_movie
from pipeline.movies import VideoReader
from pipeline.overlay import write_overlay
from pipeline.source import check_rows, movie_body_template, open_source, recorded_mismatch

CAMS = ("xy", "xz", "yz")
FIRST = -4
#: Per camera, the extra images stored before and after the movie's frames.
EXTRA = {"xy": (2, 0), "xz": (0, 0), "yz": (0, 1)}
CROPPED = {"xy": {"start": 2, "end": 0}, "yz": {"start": 0, "end": 1}}


@pytest.fixture(autouse=True)
def _few_template_frames(monkeypatch):
    """The body template from 4 frames instead of 48 (speed)."""
    monkeypatch.setattr(process, "TEMPLATE_FRAMES", 4)


@pytest.fixture(scope="module")
def cropped(truth_outputs, tmp_path_factory):
    """(outputs of the .cine movie, the movie, its frames per camera as the movie holds
    them, the avi movie's outputs)."""
    out, movie = truth_outputs
    root = tmp_path_factory.mktemp("cropped")
    cine = root / "cine"
    cine.mkdir()
    shutil.copy(movie / "calibration.toml", cine)
    frames = {}
    for cam in CAMS:
        with VideoReader(movie / f"{cam}.avi") as r:
            frames[cam] = [r.read(i) for i in range(len(r))]
        before, after = EXTRA[cam]
        # the extra images: the movie's own frames out of order, so a wrong offset shows
        stored = frames[cam][::-1][:before] + frames[cam] + frames[cam][::-1][:after]
        h, w = stored[0].shape
        write_cine(cine / f"{cam}.cine", stored, CineInfo(
            width=w, height=h, bit_count=8, real_bpp=8, fps=8000.0, exposure_ns=20_000,
            first_image_no=FIRST - before, image_count=len(stored)))
    done = root / "out" / "cine"
    shutil.copytree(out, done, ignore=shutil.ignore_patterns("overlay*"))
    table = pd.read_csv(done / "kinematics.csv")
    table["frame"] = FIRST + np.arange(len(table))
    table.to_csv(done / "kinematics.csv", index=False)
    info = json.loads((done / "reconstruction.json").read_text())
    info.update(movie=str(cine), calibration=str(cine / "calibration.toml"), first_frame=FIRST,
                last_frame=FIRST + len(table) - 1, frames_cropped=CROPPED)
    (done / "reconstruction.json").write_text(json.dumps(info))
    return done, cine, frames, out


def test_the_recorded_cropping_gives_the_tolerance():
    assert recorded_mismatch({}) == 0
    assert recorded_mismatch({"frames_cropped": {}}) == 0
    assert recorded_mismatch({"frames_cropped": CROPPED}) == 2
    assert recorded_mismatch({"frames_cropped": {"xz": {"start": 0, "end": 3}}}) == 3
    for bad in ({"xz": {"start": -1, "end": 0}}, {"xz": {"start": 1.5, "end": 0}},
                {"xz": [1, 0]}, ["xz"]):
        with pytest.raises(InputError, match=r"out/reconstruction\.json: bad frames_cropped"):
            recorded_mismatch({"frames_cropped": bad}, "out/reconstruction.json")


def test_a_cropped_movie_is_opened_again_as_it_was_processed(cropped):
    """Opened with the recorded tolerance, every camera at its own offset, by ``read`` and
    ``sample_at`` alike; the table's frame numbers are the movie's (not the first camera's,
    which starts two frames earlier)."""
    done, cine, frames, _ = cropped
    with pytest.raises(InputError, match="cameras start at different frame numbers"):
        open_movie(cine)  # as hullrec process without --max-frame-mismatch
    fitted = read_fitted_movie(done)
    with open_source(fitted) as src:
        assert (src.first_frame, src.n_frames) == (FIRST, 16)
        assert src.cropped == {"xy": (2, 0), "yz": (0, 1)}
        assert src.readers["xy"].first_frame == FIRST - 2
        check_rows(fitted, src)
        want = [15, 0, 7, 0]
        for i, got in zip(want, src.sample_at(want), strict=True):
            for c, cam in enumerate(CAMS):
                np.testing.assert_array_equal(got[c], frames[cam][i])
                np.testing.assert_array_equal(src.read(i)[c], frames[cam][i])


def test_overlay_and_template_of_a_cropped_movie_are_those_of_the_uncropped_one(cropped):
    """The body template measured again and the contact sheet's scores are the same from
    the cropped .cine movie as from the same frames as videos."""
    done, _, _, avi_out = cropped
    templates = [movie_body_template(read_fitted_movie(d)) for d in (done, avi_out)]
    np.testing.assert_array_equal(templates[0].points, templates[1].points)
    assert len(templates[0].points) > 100
    res = [write_overlay(d, frames=(None, None), every=8, worst=4) for d in (done, avi_out)]
    assert res[0].frames == 2
    np.testing.assert_array_equal(np.array(res[0].sheet_scores), np.array(res[1].sheet_scores))
    assert res[0].sheet_frames == tuple(FIRST + f for f in res[1].sheet_frames)


def test_a_movie_whose_frames_are_not_the_recorded_ones(cropped, tmp_path):
    done, _, _, _ = cropped
    copy = tmp_path / "cine"
    shutil.copytree(done, copy)
    info = json.loads((copy / "reconstruction.json").read_text())
    info.update(first_frame=FIRST + 1)
    (copy / "reconstruction.json").write_text(json.dumps(info))
    with pytest.raises(InputError, match=r"frames -4\.\.11, but .*reconstruction\.json records "
                                         r"frames -3\.\.11"):
        open_source(read_fitted_movie(copy))
    info.update(first_frame=FIRST, frames_cropped={"xy": {"start": 1, "end": 0}})
    (copy / "reconstruction.json").write_text(json.dumps(info))
    with pytest.raises(InputError, match=r"at most 1 frame"):
        open_source(read_fitted_movie(copy))


def test_the_onset_read_from_movie_toml_is_noted(cropped, tmp_path, caplog):
    """An ``onset_frame`` from movie.toml in a movie not numbered from 0: a warning that says
    which numbering is used, kept for summary.json (``onset_note``)."""
    _, cine, _, _ = cropped
    copy = tmp_path / "cine"
    shutil.copytree(cine, copy)
    with open_movie(copy, max_frame_mismatch=2) as m:  # the onset from the trigger
        assert (m.onset_source, m.onset_note) == ("trigger", None)
        assert process.frames_record(m)["onset_note"] is None
    (copy / "movie.toml").write_text("onset_frame = 3\n")
    with caplog.at_level(logging.WARNING, logger="pipeline.moviedir"):
        with open_movie(copy, max_frame_mismatch=2) as m:
            record = process.frames_record(m)
    note = ("onset_frame 3 is read as a camera frame number (this movie's frames are numbered "
            "-4..11, not from 0); read as a 0-based frame index, as older hullrec versions read "
            "it, it would be camera frame -1")
    assert (m.onset_frame, m.onset_source, m.onset_note) == (3, "movie.toml", note)
    assert record["onset_note"] == note
    assert f"movie.toml: {note}" in caplog.text
