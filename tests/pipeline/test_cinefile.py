"""The Phantom .cine format: headers written and read back, images stored bottom-up, files that
pims reads frame for frame, the header of a real file."""

import importlib.util
import struct

import numpy as np
import pytest

from pipeline.cinefile import (
    CineInfo,
    CineWriter,
    cine_header,
    cine_image,
    parse_cine_header,
    read_cine_info,
    time64,
    time64_iso,
    write_cine,
)
from pipeline.errors import InputError
from pipeline.movies import CineReader


def _info(bits=16, real=12, **kw):
    base = dict(width=37, height=21, bit_count=bits, real_bpp=real, fps=8000.0,
                exposure_ns=20_000, first_image_no=-7, image_count=12, description="test rig")
    return CineInfo(**{**base, **kw})


def _frames(rng, info, n=None):
    dtype = np.uint8 if info.bit_count == 8 else np.uint16
    return [rng.integers(0, 1 << info.real_bpp, (info.height, info.width)).astype(dtype)
            for _ in range(n or info.image_count)]


@pytest.mark.parametrize("bits, real", [(8, 8), (16, 12), (16, 16)])
def test_the_header_reads_back_what_was_written(bits, real):
    info = _info(bits, real, trigger_time64=time64(1_500_000_000.25))
    head = cine_header(info, annotation_bytes=6)
    assert parse_cine_header(head) == info
    (kind, size, compression, version, first_movie, total, first, count, off_bitmap,
     off_setup, off_offsets, trigger) = struct.unpack_from("<2sHHHiIiIIIIQ", head)
    assert (kind, size, compression, version) == (b"CI", 44, 0, 1)
    assert (first_movie, total, first, count) == (-7, 12, -7, 12)
    assert (off_bitmap, off_setup) == (44, 84) and trigger == info.trigger_time64
    assert struct.unpack_from("<IiiHH", head, 44) == (40, 37, 21, 1, bits)
    # one int64 offset per image, the first just past the offsets, then image after image
    offsets = np.frombuffer(head[off_offsets:], "<i8")
    assert len(offsets) == 12 and offsets[0] == len(head)
    assert set(np.diff(offsets)) == {8 + 6 + 37 * 21 * bits // 8}


def test_images_are_stored_bottom_up_after_their_annotation(rng):
    info = _info()
    frame = _frames(rng, info, 1)[0]
    block = cine_image(frame, info, annotation=b"abc", annotation_bytes=6)
    annotation_size, = struct.unpack_from("<I", block)
    assert annotation_size == 8 + 6 and block[4:10] == b"abc\0\0\0"
    image_size, = struct.unpack_from("<I", block, annotation_size - 4)
    assert image_size == 37 * 21 * 2 == len(block) - annotation_size
    pixels = np.frombuffer(block[annotation_size:], "<u2").reshape(21, 37)
    np.testing.assert_array_equal(pixels[0], frame[-1])  # the first stored row: the bottom
    np.testing.assert_array_equal(pixels[::-1], frame)


@pytest.mark.parametrize("bits, real", [(8, 8), (16, 12), (16, 16)])
def test_pims_reads_the_written_file_frame_for_frame(tmp_path, rng, bits, real):
    pims = pytest.importorskip("pims")
    info = _info(bits, real)
    frames = _frames(rng, info)
    path = tmp_path / "xy.cine"
    with CineWriter(path, info, annotation_bytes=5) as w:
        for k, f in enumerate(frames):
            w.write(f, annotation=bytes([k]) * 5)
    cine = pims.Cine(str(path))
    try:
        assert len(cine) == 12 and cine.frame_shape == (37, 21)
        for k in range(12):
            got = np.asarray(cine.get_frame(k))
            assert got.dtype == frames[k].dtype
            np.testing.assert_array_equal(got, frames[k])
        setup = cine.setup_fields_dict
        assert (setup["frame_rate"], setup["shutter_ns"], setup["real_bpp"]) == (8000, 20000,
                                                                                  real)
        assert cine.header_dict["first_image_no"] == -7
        # image k is numbered first + k from the trigger: its time is (first + k) / fps
        assert cine.get_time_to_trigger(0) == pytest.approx(-7 / 8000, abs=1e-7)
        assert cine.get_time_to_trigger(7) == pytest.approx(0, abs=1e-7)
        assert cine.all_exposures[3] == pytest.approx(20e-6, abs=2**-32)  # s, to 1/2³² s
    finally:
        cine.close()


def test_the_camera_reader_reads_the_header(tmp_path, rng):
    pytest.importorskip("pims")
    info = _info(16, 12, trigger_time64=time64(1_450_137_600.000125))
    frames = _frames(rng, info)
    write_cine(tmp_path / "xz.cine", frames, info)
    with CineReader(tmp_path / "xz.cine") as r:
        assert (r.first_frame, r.last_frame, len(r)) == (-7, 4, 12)
        assert (r.fps, r.exposure_us, r.bit_depth, r.trigger_frame) == (8000.0, 20.0, 12, 0)
        assert r.trigger_time == "2015-12-15T00:00:00.000125Z"
        assert r.shape == (21, 37) and r.dtype == np.uint16
        np.testing.assert_array_equal(r.read(11), frames[11])
        assert r.describe() == {"file": "xz.cine", "first_frame": -7, "frames": 12,
                                "fps": 8000.0, "exposure_us": 20.0, "bit_depth": 12,
                                "trigger_time": "2015-12-15T00:00:00.000125Z"}


def test_a_writer_leaves_a_whole_file_or_none(tmp_path, rng):
    info = _info(8, 8)
    frames = _frames(rng, info)
    path = tmp_path / "yz.cine"
    with pytest.raises(RuntimeError), CineWriter(path, info) as w:
        w.write(frames[0])
        raise RuntimeError("killed mid-movie")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="11 images written, the header promises 12"):
        write_cine(path, frames[:11], info)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="no more can be written"):
        write_cine(path, frames + frames[:1], info)
    assert list(tmp_path.iterdir()) == []
    write_cine(path, frames, info)
    assert [p.name for p in tmp_path.iterdir()] == ["yz.cine"]


@pytest.mark.parametrize("change, message", [
    (dict(fps=7999.5), "whole, positive frame rate"),
    (dict(bit_count=12, real_bpp=12), "8 or 16 bits per pixel"),
    (dict(real_bpp=14, bit_count=8), "does not fit in 8-bit pixels"),
    (dict(image_count=0), "image count 0"),
    (dict(trigger_time64=0), "image times before 1970"),
])
def test_headers_that_cannot_be_written(change, message):
    with pytest.raises(ValueError, match=message):
        cine_header(_info(**change))


def test_frames_that_do_not_fit(rng):
    info = _info(16, 12)
    with pytest.raises(ValueError, match="beyond the real bit depth 12"):
        cine_image(np.full((21, 37), 4096, np.uint16), info)
    with pytest.raises(ValueError, match="takes uint16 frames, not uint8"):
        cine_image(np.zeros((21, 37), np.uint8), info)
    with pytest.raises(ValueError, match=r"shape \(37, 21\)"):
        cine_image(np.zeros((37, 21), np.uint16), info)


def test_time64():
    assert time64(1.5) == (1 << 32) + (1 << 31)
    assert time64_iso(time64(1_450_137_600.5)) == "2015-12-15T00:00:00.500000Z"


def test_not_a_cine_header():
    with pytest.raises(InputError, match=r"x\.cine: not a Phantom \.cine"):
        parse_cine_header(b"RIFF" + bytes(60), "x.cine")
    with pytest.raises(InputError, match="no bitmap header"):
        parse_cine_header(cine_header(_info())[:60], "x.cine")


def _patched(good: bytes, offset: int, fmt: str, *values) -> bytes:
    data = bytearray(good)
    struct.pack_into(fmt, data, offset, *values)
    return bytes(data)


def test_a_header_that_claims_more_than_the_file_holds(tmp_path, rng):
    """``read_cine_info`` checks the header's counts and offsets against the file's size
    (``CineReader`` relies on it): one line naming the file, before pims reads anything."""
    info = _info(8, 8)
    path = tmp_path / "xy.cine"
    write_cine(path, _frames(rng, info), info)
    good = path.read_bytes()
    assert read_cine_info(path) == info
    off_offsets = struct.unpack_from("<I", good, 32)[0]
    cases = [
        (_patched(good, 20, "<I", 0), "the .cine holds no images"),  # ImageCount
        (_patched(good, 20, "<I", 13), r"claims 13 images of a recording of 12"),
        (_patched(_patched(good, 12, "<I", 10**9), 20, "<I", 10**9),  # and TotalImageCount
         rf"claims 1000000000 images, more than its {len(good)} bytes hold"),
        (_patched(good, 28, "<I", len(good)), "more than its"),  # OffSetup past the end
        (good[:off_offsets + 8 * 11], r"claims 12 images, more than its \d+ bytes hold"),
    ]
    for data, message in cases:
        path.write_bytes(data)
        with pytest.raises(InputError, match=rf"xy\.cine: .*{message}"):
            read_cine_info(path)
        if importlib.util.find_spec("pims") is not None:
            with pytest.raises(InputError, match=message):
                CineReader(path)
    # the header's bytes alone are not checked against a size they do not know
    assert parse_cine_header(_patched(good, 20, "<I", 13)[:4096]).image_count == 13


#: Setup fields whose values in the real file are its camera's own rather than what a
#: ``CineInfo`` holds: post-trigger images, first image and image count of the recording
#: (not of the saved cut), the sensor's black and white levels, and the description (which
#: in this file begins with a NUL byte). Each is checked at its offset for the value the
#: real file holds instead of against hullrec's bytes.
CAMERAS_OWN = {"post_trigger_16": 1, "post_trigger": 1, "first_image": -100,
               "image_count": 1000, "black_level": 64, "white_level": 4064}
DESCRIPTION = {"description_old", "description"}


def test_a_real_cine_header(shared_data):
    """The fields sit where the format document puts them: a real Phantom file (software
    781, 12-bit data in 16-bit words) read without pims, and every byte hullrec writes for a
    field compared with the real file's bytes at that field's offset."""
    from dataclasses import replace

    from pipeline.cinefile import _SETUP, MAX_HEADER_BYTES

    path = shared_data / "cine" / "cine_781.cine"
    info = read_cine_info(path)
    assert (info.width, info.height, info.bit_count, info.real_bpp) == (256, 256, 16, 12)
    assert (info.first_image_no, info.image_count, info.last_image_no) == (-5417, 15, -5403)
    assert (info.fps, info.exposure_ns, info.software_version) == (90000.0, 10_000, 781)
    assert info.trigger_time == "2019-02-26T23:17:26.525629Z"
    real = path.read_bytes()[:MAX_HEADER_BYTES]
    mine = cine_header(info)
    assert parse_cine_header(mine) == info

    def same(a, b, what):
        assert mine[a:b] == real[a:b], (what, mine[a:b], real[a:b])

    # CINEFILEHEADER: type, header size, compression, version; first image number and image
    # count; bitmap and setup offsets; trigger time (bytes 8-16 are the whole recording's
    # first image and count, 32-36 the image offsets' place, which the tagged blocks set)
    for a, b, what in ((0, 8, "type .. version"), (16, 24, "first image, count"),
                       (24, 32, "offsets of bitmap and setup"), (36, 44, "trigger time")):
        same(a, b, what)
    # BITMAPINFOHEADER: size, width, height, planes, bit count, compression, image size;
    # colours used and important (68-76: pixels per metre, left 0)
    same(44, 68, "bitmap size .. image size")
    same(76, 84, "colours")
    setup = struct.unpack_from("<I", real, 28)[0]
    checked = []
    for name, (off, fmt) in _SETUP.items():
        a, b = setup + off, setup + off + struct.calcsize("<" + fmt)
        if name in CAMERAS_OWN:
            assert struct.unpack_from("<" + fmt, real, a)[0] == CAMERAS_OWN[name], name
        elif name in DESCRIPTION:
            # the real text after its leading NUL, written by hullrec after any first byte
            text = real[a + 1:b].split(b"\0", 1)[0]
            assert text.startswith(b"ingle bubble burst."), name
            again = cine_header(replace(info, description="S" + text.decode()))
            assert again[a + 1:a + 1 + len(text)] == text, name
        else:
            same(a, b, name)
            checked.append(name)
    assert len(checked) == len(_SETUP) - len(CAMERAS_OWN) - len(DESCRIPTION) == 15
