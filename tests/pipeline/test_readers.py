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
    assert info.fps is None and info.onset_frame == 0 and info.pulse_ms == 5.8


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
