"""Camera readers and movie directories: what the generator writes is read back exactly; a
real Phantom .cine is read top-down at its real bit depth; bad movies give one-line errors."""

import shutil

import cv2
import numpy as np
import pytest

from calibration import write_calibration
from calibration.synthetic import lab_rig
from pipeline.errors import InputError
from pipeline.moviedir import find_camera_files, open_movie, read_movie_toml
from pipeline.movies import CineReader, FolderReader, FrameWriter, VideoReader, open_camera


def _frames(rng, n=12, shape=(48, 64), dtype=np.uint8):
    hi = 255 if dtype == np.uint8 else 4095
    return [rng.integers(0, hi, shape).astype(dtype) for _ in range(n)]


def test_video_round_trip_and_sampling(tmp_path, rng):
    frames = _frames(rng)
    with FrameWriter(tmp_path / "xy.avi") as w:
        for f in frames:
            w.write(f)
    with VideoReader(tmp_path / "xy.avi") as r:
        assert len(r) == 12 and r.shape == (48, 64) and r.dtype == np.uint8
        for i in (0, 5, 3, 11):
            np.testing.assert_array_equal(r.read(i), frames[i])
        got = r.sample([2, 7, 9])
        for i, g in zip([2, 7, 9], got, strict=True):
            np.testing.assert_array_equal(g, frames[i])
        assert not r.random_access


def test_video_sampling_from_the_start_after_a_read(tmp_path, rng):
    """A sample that starts at the frame last read (here frame 0, which opening the video
    reads) returns each frame asked for, not its predecessor: the sample rewinds the decoder
    and must decode that frame again rather than take it from the cache."""
    frames = _frames(rng)
    with FrameWriter(tmp_path / "xy.avi") as w:
        for f in frames:
            w.write(f)
    for first in (0, 4):
        with VideoReader(tmp_path / "xy.avi") as r:
            r.read(first)  # the decoder is now past the first frame asked for
            want = [first, first + 2, first + 5, 11]
            for i, g in zip(want, r.sample(want), strict=True):
                np.testing.assert_array_equal(g, frames[i])
            np.testing.assert_array_equal(r.read(first + 1), frames[first + 1])


def test_folder_reader_keeps_16_bit(tmp_path, rng):
    frames = _frames(rng, n=5, dtype=np.uint16)
    with FrameWriter(tmp_path / "xz") as w:
        for f in frames:
            w.write(f)
    r = open_camera(tmp_path / "xz")
    assert isinstance(r, FolderReader) and r.dtype == np.uint16 and len(r) == 5
    np.testing.assert_array_equal(r.read(4), frames[4])


def test_real_cine_orientation_and_bit_depth(shared_data):
    path = shared_data / "cine" / "cine_781.cine"
    with CineReader(path) as r:
        assert len(r) == 15 and r.shape == (256, 256) and r.dtype == np.uint16
        assert r.bit_depth == 12 and r.fps == 90000
        assert r.first_frame == -5417  # numbered from the trigger (the header's first image)
        f = r.read(0).astype(float)
        assert f.max() <= 4095
        # Phantom stores rows bottom-up; rows come back top-down: the dark rod of this movie
        # enters from the bottom edge of the picture, the top rows are bright background
        assert f[:5].mean() == pytest.approx(2900.6, abs=1)
        assert f[-5:].mean() == pytest.approx(2732.1, abs=1)
        raw = np.fromfile(path, dtype=np.uint8)
        # the same pixels, read raw from the file: the last stored row is the top one
        offsets = r._cine.image_locations
        start = int(offsets[0])
        annotation = int(np.frombuffer(raw[start:start + 4].tobytes(), np.uint32)[0])
        pix = np.frombuffer(raw[start + annotation:start + annotation + 256 * 256 * 2]
                            .tobytes(), np.uint16).reshape(256, 256)
        np.testing.assert_array_equal(r.read(0), pix[::-1])


def _movie(tmp_path, rng, n=(10, 10, 10), names=("xy", "xz", "yz")):
    d = tmp_path / "m1"
    d.mkdir()
    write_calibration(d / "calibration.toml", lab_rig(seed=1, size=(64, 48)))
    for name, k in zip(names, n, strict=True):
        with FrameWriter(d / f"{name}.avi") as w:
            for f in _frames(rng, n=k):
                w.write(f)
    (d / "movie.toml").write_text("fps = 6000\nonset_frame = 3\n")
    return d


def test_open_movie(tmp_path, rng):
    d = _movie(tmp_path, rng)
    with open_movie(d) as m:
        assert m.fps == 6000 and m.n_frames == 10 and m.info.onset_frame == 3
        assert list(m.readers) == ["xy", "xz", "yz"]
        assert len(m.read(4)) == 3
        idx, frames = m.sample(4)
        assert len(idx) == len(frames) == 4


def test_camera_files_by_name(tmp_path):
    for n in ("xy_001.cine", "xz.avi", "yz", "notes.txt"):
        p = tmp_path / n
        if "." in n:
            p.write_bytes(b"")
        else:
            p.mkdir()
            (p / "000001.png").write_bytes(b"")
    found = find_camera_files(tmp_path, ["xy", "xz", "yz"])
    assert {k: v.name for k, v in found.items()} == {"xy": "xy_001.cine", "xz": "xz.avi",
                                                     "yz": "yz"}


@pytest.mark.parametrize("case, message", [
    ("missing", "no movie file for camera 'yz'"),
    ("counts", "different frame counts"),
    ("truncated", "OpenCV cannot open|no readable frame"),
    ("names", "cam_xy.avi, cam_xz.avi, cam_yz.avi matches no camera"),
    ("toml", "fps must be positive"),
    ("typo", "unknown key"),
    ("nocalib", "no calibration.toml"),
])
def test_bad_movies(tmp_path, rng, case, message):
    d = _movie(tmp_path, rng, n=(10, 9, 10) if case == "counts" else (10, 10, 10))
    if case == "missing":
        (d / "yz.avi").unlink()
    elif case == "truncated":
        (d / "xz.avi").write_bytes((d / "xz.avi").read_bytes()[:300])
    elif case == "names":
        for n in ("xy", "xz", "yz"):
            shutil.move(d / f"{n}.avi", d / f"cam_{n}.avi")
    elif case == "toml":
        (d / "movie.toml").write_text("fps = -5\n")
    elif case == "typo":
        (d / "movie.toml").write_text("fpss = 4000\n")
    elif case == "nocalib":
        (d / "calibration.toml").unlink()
    with pytest.raises(InputError, match=message) as err:
        open_movie(d)
    assert "\n" not in str(err.value)


def test_movie_toml_defaults(tmp_path):
    info = read_movie_toml(tmp_path / "absent.toml")
    # no onset: hullrec process takes the cameras' trigger, else the first frame
    assert info.fps is None and info.onset_frame is None and info.pulse_ms == 5.8


def test_sample_near_the_start_of_videos(tmp_path, rng):
    d = _movie(tmp_path, rng)
    with open_movie(d) as m:
        idx, _ = m.sample(4, video_span=6)
        assert idx.max() <= 5


def test_truncated_frames_are_an_error(tmp_path, rng):
    frames = _frames(rng, n=3)
    folder = tmp_path / "cam"
    with FrameWriter(folder) as w:
        for f in frames:
            w.write(f)
    (folder / "000001.png").write_bytes(b"not a png")
    r = FolderReader(folder)
    with pytest.raises(InputError, match=r"000001\.png: unreadable image"):
        r.read(1)
    cv2.imwrite(str(folder / "000001.png"), np.zeros((10, 10), np.uint8))
    with pytest.raises(InputError, match="differs from the first frame"):
        r.read(1)


def test_image_folder_movies_are_found(tmp_path, rng):
    from pipeline.batch import find_movies

    movie = tmp_path / "exp" / "m7"
    for cam in ("xy", "xz", "yz"):
        with FrameWriter(movie / cam) as w:
            for f in _frames(rng, n=3):
                w.write(f)
    assert [m.name for m in find_movies([tmp_path / "exp"])] == ["m7"]


def test_every_camera_file_needs_its_camera(tmp_path, rng):
    from calibration import Calibration, read_calibration

    d = _movie(tmp_path, rng)
    (d / "plots").mkdir()  # a folder with a figure or two is not a camera
    cv2.imwrite(str(d / "plots" / "fig1.png"), _frames(rng, n=1)[0])
    with open_movie(d) as m:
        assert list(m.readers) == ["xy", "xz", "yz"]
    calib = read_calibration(d / "calibration.toml")
    two = Calibration(calib.cameras[:2], up=calib.up)
    write_calibration(d / "calibration.toml", two)  # yz left out of the calibration
    with pytest.raises(InputError, match=r"yz.avi matches no camera of .*calibration.toml "
                                         r"\(cameras: xy, xz\)"):
        open_movie(d)
    with open_movie(d, cameras=("xy", "xz")) as m:  # unless the cameras are named
        assert list(m.readers) == ["xy", "xz"] and m.calibration.names == ("xy", "xz")
    (d / "yz.avi").unlink()
    with pytest.raises(InputError, match=r"2 camera\(s\) \(xy, xz\); 3 are needed unless "
                                         "--cameras"):
        open_movie(d)
    with pytest.raises(InputError, match="no camera 'yz'"):
        open_movie(d, cameras=("xy", "yz"))
    with pytest.raises(InputError, match="at least two cameras"):
        open_movie(d, cameras=("xy",))


def test_a_frame_size_against_the_calibration_is_w_by_h(tmp_path, rng):
    from calibration import Calibration, Camera, read_calibration

    d = _movie(tmp_path, rng)
    calib = read_calibration(d / "calibration.toml")
    cams = [Camera(c.name, c.dlt, 60, 48) if c.name == "xz" else c for c in calib.cameras]
    write_calibration(d / "calibration.toml", Calibration(tuple(cams), up=calib.up))
    with pytest.raises(InputError, match=r"xz.avi: frames are 64×48 \(W×H\) but .* says "
                                         r"60×48 for xz"):
        open_movie(d)


def test_an_unwritable_output_fails_before_any_work(tmp_path, rng):
    from pipeline.batch import process_all

    d = _movie(tmp_path, rng)
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(InputError, match=r"file/out: cannot write the outputs here"):
        process_all([d], blocker / "out")


def _folder_movie(tmp_path, rng, numbers: dict):
    """A movie of PNG folders whose files carry the given frame numbers (per camera)."""
    d = tmp_path / "pngs"
    d.mkdir()
    write_calibration(d / "calibration.toml", lab_rig(seed=1, size=(64, 48)))
    frames = _frames(rng, n=1 + max(max(v) for v in numbers.values()))
    for cam, nums in numbers.items():
        (d / cam).mkdir()
        for n in nums:
            cv2.imwrite(str(d / cam / f"{cam}_C001S0001_{n:06d}.png"), frames[n])
    return d, frames


def test_image_folders_are_matched_by_frame_number(tmp_path, rng):
    ok = list(range(3, 15))
    d, frames = _folder_movie(tmp_path, rng, {"xy": ok, "xz": ok, "yz": ok})
    with open_movie(d) as m:
        assert m.n_frames == 12 and all(r.first_frame == 3 for r in m.readers.values())
        np.testing.assert_array_equal(m.read(2)[0], frames[5])


@pytest.mark.parametrize("numbers, message", [
    # one camera missing frame 7 but holding an extra one (same count): not a frame late
    ({"xz": [*range(3, 7), *range(8, 16)]}, r"pngs/xz: frame 7 is missing \(frames 3..15, "
                                            r"1 missing in all\)"),
    ({"xz": list(range(4, 16))}, r"start at different frame numbers: xy 3, xz 4, yz 3"),
])
def test_cameras_out_of_step_are_errors(tmp_path, rng, numbers, message):
    ok = list(range(3, 15))
    d, _ = _folder_movie(tmp_path, rng, {"xy": ok, "yz": ok, **numbers})
    with pytest.raises(InputError, match=message):
        open_movie(d)


def test_frame_names_need_one_number_each(tmp_path, rng):
    d = tmp_path / "f"
    d.mkdir()
    img = _frames(rng, n=1)[0]
    for name in ("a_3.png", "b_4.png"):
        cv2.imwrite(str(d / name), img)
    assert FolderReader(d).first_frame == 3
    cv2.imwrite(str(d / "c_003.png"), img)
    with pytest.raises(InputError, match=r"f: frame 3 twice \(a_3.png, c_003.png\)"):
        FolderReader(d)
    (d / "c_003.png").unlink()
    cv2.imwrite(str(d / "extra.png"), img)
    with pytest.raises(InputError, match=r"extra.png: no frame number in the file name"):
        FolderReader(d)


def _cine_movie(tmp_path, rng, ranges=None, fps=None, toml=None, size=(64, 48)):
    """Three .cine cameras; ``ranges``: per camera (first image number, count), default
    (-5, 12); ``fps``: per camera frame rate, default 8000. Returns the folder and the frames
    of every camera."""
    from pipeline.cinefile import CineInfo, write_cine

    d = tmp_path / "cine"
    d.mkdir()
    write_calibration(d / "calibration.toml", lab_rig(seed=1, size=size))
    frames = {}
    for cam in ("xy", "xz", "yz"):
        first, n = (ranges or {}).get(cam, (-5, 12))
        frames[cam] = _frames(rng, n=n, shape=size[::-1], dtype=np.uint16)
        write_cine(d / f"{cam}.cine", frames[cam], CineInfo(
            width=size[0], height=size[1], bit_count=16, real_bpp=12,
            fps=(fps or {}).get(cam, 8000.0), exposure_ns=20_000, first_image_no=first,
            image_count=n))
    if toml is not None:
        (d / "movie.toml").write_text(toml)
    return d, frames


def test_a_cine_movie_is_numbered_from_its_trigger(tmp_path, rng):
    d, frames = _cine_movie(tmp_path, rng)
    with open_movie(d) as m:
        assert (m.first_frame, m.n_frames, m.fps) == (-5, 12, 8000.0)
        assert (m.onset_frame, m.onset_source, m.cropped) == (0, "trigger", {})
        np.testing.assert_array_equal(m.frame_numbers, np.arange(-5, 7))
        np.testing.assert_array_equal(m.read(5)[2], frames["yz"][5])  # frame 0: the trigger
    (d / "movie.toml").write_text("onset_frame = -2\nfps = 7000\n")
    with open_movie(d) as m:  # movie.toml wins
        assert (m.onset_frame, m.onset_source, m.fps) == (-2, "movie.toml", 7000.0)


def test_without_a_trigger_the_onset_is_the_first_frame(tmp_path, rng):
    ok = list(range(3, 15))
    d, _ = _folder_movie(tmp_path, rng, {"xy": ok, "xz": ok, "yz": ok})
    with open_movie(d) as m:
        assert (m.first_frame, m.onset_frame, m.onset_source) == (3, 3, "first-frame")
    d = _movie(tmp_path, rng)
    (d / "movie.toml").unlink()
    with open_movie(d) as m:  # a video: frames from 0, as before
        assert (m.first_frame, m.onset_frame, m.onset_source) == (0, 0, "first-frame")


def test_cameras_with_a_few_extra_frames_are_cropped(tmp_path, rng):
    d, frames = _cine_movie(tmp_path, rng, {"xz": (-7, 14), "yz": (-5, 13)})
    with pytest.raises(InputError, match=r"cameras start at different frame numbers: xy.cine "
                                         r"-5, xz.cine -7, yz.cine -5; they may differ by at "
                                         r"most 0 frame\(s\) \(hullrec process "
                                         r"--max-frame-mismatch\)"):
        open_movie(d)
    with pytest.raises(InputError, match=r"at most 1 frame"):
        open_movie(d, max_frame_mismatch=1)
    with open_movie(d, max_frame_mismatch=2) as m:
        assert (m.first_frame, m.n_frames) == (-5, 12)
        assert m.cropped == {"xz": (2, 0), "yz": (0, 1)}
        for i in (0, 11):
            got = m.read(i)
            np.testing.assert_array_equal(got[0], frames["xy"][i])
            np.testing.assert_array_equal(got[1], frames["xz"][i + 2])
            np.testing.assert_array_equal(got[2], frames["yz"][i])
        _, sampled = m.sample(3)
        np.testing.assert_array_equal(sampled[-1][1], frames["xz"][13])


def test_frames_of_a_cropped_movie_are_read_at_each_cameras_offset(tmp_path, rng):
    """``Movie.sample_at``: any order, repeats, each camera at its own offset; a frame beyond
    the movie's is an error even where a camera holds an extra one."""
    d, frames = _cine_movie(tmp_path, rng, {"xy": (-7, 14), "yz": (-5, 13)})
    with open_movie(d, max_frame_mismatch=2) as m:
        assert m.cropped == {"xy": (2, 0), "yz": (0, 1)}
        want = [11, 0, 11, 4]
        got = m.sample_at(want)
        assert len(got) == 4 and all(len(fs) == 3 for fs in got)
        for i, fs in zip(want, got, strict=True):
            np.testing.assert_array_equal(fs[0], frames["xy"][i + 2])
            np.testing.assert_array_equal(fs[1], frames["xz"][i])
            np.testing.assert_array_equal(fs[2], frames["yz"][i])
        assert m.sample_at([]) == []
        for bad in (12, -1):
            with pytest.raises(IndexError, match=rf"frame {bad} out of range 0\.\.11"):
                m.sample_at([0, bad])
            with pytest.raises(IndexError, match=rf"frame {bad} out of range 0\.\.11"):
                m.read(bad)  # yz holds a 13th frame, the movie does not


def test_cameras_that_disagree_are_named(tmp_path, rng):
    d, _ = _cine_movie(tmp_path, rng, {"yz": (-5, 13)})
    with pytest.raises(InputError, match=r"cameras have different frame counts: xy.cine 12 "
                                         r"\(frames -5..6\), xz.cine 12 \(frames -5..6\), "
                                         r"yz.cine 13 \(frames -5..7\)"):
        open_movie(d)
    shutil.rmtree(d)
    d, _ = _cine_movie(tmp_path, rng, fps={"xz": 7500.0})
    with pytest.raises(InputError, match=r"cameras record different frame rates: xy.cine "
                                         r"8000 fps, xz.cine 7500 fps, yz.cine 8000 fps"):
        open_movie(d, max_frame_mismatch=5)


def test_an_onset_outside_the_frames_is_an_error(tmp_path, rng):
    d, _ = _cine_movie(tmp_path, rng, {c: (3, 12) for c in ("xy", "xz", "yz")})
    with pytest.raises(InputError, match=r"movie.toml: no onset_frame, and the cameras' "
                                         r"trigger \(frame 0\) is not among the recorded "
                                         r"frames \(3..14\); give onset_frame in movie.toml"):
        open_movie(d)
    (d / "movie.toml").write_text("onset_frame = 15\n")
    with pytest.raises(InputError, match=r"onset_frame 15 is not among the movie's frames "
                                         r"\(3..14\)"):
        open_movie(d)


def test_a_movie_of_real_cine_files(shared_data, tmp_path):
    """Three copies of a real Phantom file: its images -5417..-5403 were saved long before its
    trigger, so the onset must come from movie.toml."""
    d = tmp_path / "real"
    d.mkdir()
    write_calibration(d / "calibration.toml", lab_rig(seed=1, size=(256, 256)))
    for cam in ("xy", "xz", "yz"):
        shutil.copy(shared_data / "cine" / "cine_781.cine", d / f"{cam}.cine")
    with pytest.raises(InputError, match=r"trigger \(frame 0\) is not among the recorded "
                                         r"frames \(-5417..-5403\)"):
        open_movie(d)
    (d / "movie.toml").write_text("onset_frame = -5410\n")
    with open_movie(d) as m:
        assert (m.first_frame, m.n_frames, m.fps) == (-5417, 15, 90000.0)
        assert (m.onset_frame, m.onset_source) == (-5410, "movie.toml")
        r = m.readers["xz"]
        assert (r.exposure_us, r.bit_depth) == (10.0, 12)
        assert r.trigger_time == "2019-02-26T23:17:26.525629Z"
