"""The Phantom ``.cine`` file format: its header read and written, uncompressed images written.

A ``.cine`` file (Vision Research, "The Cine File Format") is, in order and little-endian:

- ``CINEFILEHEADER`` (44 bytes): type ``CI``, header size, compression (0: uncompressed
  grey), version, first movie image, total image count, **first image number**, **image
  count**, the offsets of the bitmap header, of the setup and of the image offsets, and the
  **trigger time** (``TIME64``: seconds since 1970 UTC in the high 32 bits, the fraction of a
  second × 2³² in the low 32 bits);
- ``BITMAPINFOHEADER`` (40 bytes, as in a Windows bitmap): width, height, 8 or 16 bits per
  stored pixel, image size in bytes;
- ``SETUP``, the camera settings, packed without padding: among many fields the **frame
  rate** (Hz), the **exposure** (``ShutterNs``), the **real bit depth** (``RealBPP``: 12 for
  a 12-bit sensor stored in 16-bit words, values 0…4095), the software version and the
  setup's own length;
- tagged blocks, each ``BlockSize`` (uint32, the block's whole size), ``Type`` (uint16) and a
  uint16 that is 1 while another block follows: here type 1002, the time of every image
  (``TIME64``), and type 1003, the exposure of every image (uint32, seconds × 2³²);
- the image offsets: one int64 per image, from the start of the file;
- the images, each ``AnnotationSize`` (uint32, the annotation's whole size), annotation
  bytes, ``ImageSize`` (uint32, the pixel bytes that follow), then the pixels, **rows
  bottom-up** (the first stored row is the bottom of the picture).

Images are numbered from the trigger: the trigger image is number 0, images before it are
negative, and the file holds images ``first_image_no … first_image_no + image_count − 1``.

:func:`parse_cine_header` reads what hullrec uses from the first bytes of a file (no pims
needed; the images themselves are read through pims, :class:`pipeline.movies.CineReader`).
:func:`cine_header` and :func:`cine_image` make the bytes of an uncompressed grey file that
pims reads back frame for frame; :class:`CineWriter` and :func:`write_cine` write one, streaming
and atomically. Only the setup fields listed in ``_SETUP`` are written (the others are zero);
their offsets are those of the format document, checked against a real file
(tests/pipeline/test_cinefile.py).
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np

from .errors import InputError

__all__ = [
    "CineInfo",
    "CineWriter",
    "cine_header",
    "cine_image",
    "parse_cine_header",
    "read_cine_info",
    "time64",
    "time64_iso",
    "write_cine",
]

HEADER_SIZE = 44
BITMAP_SIZE = 40
#: The setup length Phantom software version 781 writes (a real file has it); every field
#: hullrec reads or writes lies within it.
SETUP_LENGTH = 10412
SOFTWARE_VERSION = 781
#: Tagged block types: the time and the exposure of every image.
TAG_IMAGE_TIME = 1002
TAG_EXPOSURE = 1003
#: A TIME64 second is 2³² units.
TIME64_UNIT = 1 << 32
#: The trigger time written unless told otherwise: 2015-12-15 00:00:00 UTC (a fixed date, so
#: that the same movie gives the same file).
DEFAULT_TRIGGER_TIME = 1450137600 << 32
#: Bytes ``parse_cine_header`` needs at most: header, bitmap header and setup.
MAX_HEADER_BYTES = 1 << 16

#: Setup fields (offset from the start of the setup in bytes, struct format): those read or
#: written here. Older fields (``*_16``) are kept filled for readers of old files.
_SETUP = {
    "frame_rate_16": (0, "H"),        # Hz, saturating at 65535
    "shutter_16": (2, "H"),           # µs
    "post_trigger_16": (4, "H"),
    "description_old": (19, "121s"),
    "mark": (140, "2s"),              # b"ST"
    "length": (142, "H"),             # the setup's length in bytes
    "first_image": (429, "i"),
    "image_count": (433, "I"),
    "im_width": (737, "H"),
    "im_height": (739, "H"),
    "frame_rate": (768, "I"),         # Hz
    "shutter": (772, "I"),            # µs
    "post_trigger": (780, "I"),       # images recorded from the trigger on
    "enable_color": (788, "i"),
    "software_version": (800, "I"),
    "cfa": (808, "I"),                # 0: grey sensor
    "real_bpp": (896, "I"),           # the sensor's bits per pixel
    "shutter_ns": (1568, "I"),        # exposure, ns
    "im_width_acq": (1588, "I"),
    "im_height_acq": (1592, "I"),
    "description": (1596, "4096s"),
    "black_level": (5732, "i"),
    "white_level": (5736, "i"),
}  # fmt: skip


@dataclass(frozen=True)
class CineInfo:
    """What a ``.cine`` header says about its movie (the fields hullrec reads and writes).

    Attributes
    ----------
    width, height : int
        Image size (px).
    bit_count : int
        Bits per stored pixel: 8 (``uint8`` pixels) or 16 (``uint16``).
    real_bpp : int
        The sensor's bit depth: pixel values lie in 0 … 2**real_bpp − 1 (12 for the usual
        12-bit Phantom data in 16-bit words).
    fps : float
        Frame rate (Hz); the file stores whole hertz.
    exposure_ns : int
        Exposure of each image (ns).
    first_image_no : int
        Number of the first image in the file, counted from the trigger (image 0).
    image_count : int
        Images in the file.
    trigger_time64 : int
        Time of the trigger as ``TIME64`` (:func:`time64`, :func:`time64_iso`); by default
        2015-12-15 00:00:00 UTC.
    description : str
        Free text of the setup.
    software_version : int
        Phantom software version the setup layout follows (written: 781).
    """

    width: int
    height: int
    bit_count: int
    real_bpp: int
    fps: float
    exposure_ns: int
    first_image_no: int
    image_count: int
    trigger_time64: int = DEFAULT_TRIGGER_TIME
    description: str = ""
    software_version: int = SOFTWARE_VERSION

    @property
    def last_image_no(self) -> int:
        """Number of the last image in the file."""
        return self.first_image_no + self.image_count - 1

    @property
    def exposure_us(self) -> float:
        return self.exposure_ns / 1000.0

    @property
    def trigger_time(self) -> str:
        """The trigger time, ISO 8601 UTC to the microsecond."""
        return time64_iso(self.trigger_time64)

    @property
    def dtype(self) -> np.dtype:
        return np.dtype(np.uint8 if self.bit_count == 8 else "<u2")

    @property
    def image_bytes(self) -> int:
        """Pixel bytes of one image."""
        return self.width * self.height * self.bit_count // 8

    def check(self) -> None:
        """Raise ValueError when the header could not be written as these values say."""
        if self.bit_count not in (8, 16):
            raise ValueError(f"a .cine is written with 8 or 16 bits per pixel, not "
                             f"{self.bit_count}")
        if not 1 <= self.real_bpp <= self.bit_count:
            raise ValueError(f"real bit depth {self.real_bpp} does not fit in "
                             f"{self.bit_count}-bit pixels")
        if not (0 < self.width <= 0xFFFF and 0 < self.height <= 0xFFFF):
            raise ValueError(f"image size {self.width}×{self.height} out of range")
        if not 0 < self.image_count < 2**31:
            raise ValueError(f"image count {self.image_count} out of range")
        if not (-(2**31) <= self.first_image_no and self.last_image_no < 2**31):
            raise ValueError(f"image numbers {self.first_image_no}..{self.last_image_no} "
                             "out of range")
        if not (self.fps > 0 and float(self.fps).is_integer() and self.fps < 2**32):
            raise ValueError(f"a .cine records a whole, positive frame rate in Hz, not "
                             f"{self.fps!r}")
        if not 0 <= self.exposure_ns < 2**32:
            raise ValueError(f"exposure {self.exposure_ns} ns out of range")
        if not 0 <= self.trigger_time64 < 2**64:
            raise ValueError("trigger time out of range")
        times = _image_times(self)
        if times[0] < 0 or times[-1] >= 2**64:
            raise ValueError(f"image times before 1970 or beyond 2106 (trigger time "
                             f"{self.trigger_time}, first image {self.first_image_no})")


def time64(seconds: float) -> int:
    """A time (seconds since 1970-01-01 UTC) as ``TIME64``."""
    whole = int(np.floor(seconds))
    frac = min(round((seconds - whole) * TIME64_UNIT), TIME64_UNIT - 1)
    return (whole << 32) | frac


def time64_iso(t: int) -> str:
    """A ``TIME64`` as ISO 8601 UTC to the microsecond, e.g. ``2015-12-15T00:00:00.000125Z``."""
    seconds, frac = t >> 32, t & (TIME64_UNIT - 1)
    dt = datetime.fromtimestamp(seconds, UTC) + timedelta(
        microseconds=round(frac * 1e6 / TIME64_UNIT))
    return dt.strftime("%Y-%m-%dT%H:%M:%S.%fZ")


# --------------------------------------------------------------------------------------------
# Writing


def _layout(info: CineInfo) -> tuple[int, int, int, int]:
    """Offsets of the setup, the tagged blocks and the image offsets, and of the first image."""
    off_setup = HEADER_SIZE + BITMAP_SIZE
    off_tags = off_setup + SETUP_LENGTH
    tags = (8 + 8 * info.image_count) + (8 + 4 * info.image_count)
    off_offsets = off_tags + tags
    return off_setup, off_tags, off_offsets, off_offsets + 8 * info.image_count


def _image_times(info: CineInfo) -> list[int]:
    """``TIME64`` of every image: the trigger's plus (image number / fps) seconds."""
    fps = int(info.fps)
    return [info.trigger_time64 + round(k * TIME64_UNIT / fps)
            for k in range(info.first_image_no, info.first_image_no + info.image_count)]


def image_block_size(info: CineInfo, annotation_bytes: int = 0) -> int:
    """Bytes of one stored image: annotation size, annotation, image size, pixels."""
    return 8 + annotation_bytes + info.image_bytes


def cine_header(info: CineInfo, annotation_bytes: int = 0) -> bytes:
    """Every byte of an uncompressed grey ``.cine`` before its first image.

    Parameters
    ----------
    info : CineInfo
    annotation_bytes : int
        Annotation bytes of every image (the image offsets depend on it).

    Returns
    -------
    bytes
        Header, bitmap header, setup, the tagged blocks (image times from the trigger time
        and the frame rate, exposures) and the image offsets (int64 each).

    Raises
    ------
    ValueError
        ``info`` cannot be written (:meth:`CineInfo.check`).
    """
    info.check()
    n = info.image_count
    off_setup, off_tags, off_offsets, first_image = _layout(info)
    head = struct.pack("<2sHHHiIiIIIIQ", b"CI", HEADER_SIZE, 0, 1, info.first_image_no, n,
                       info.first_image_no, n, HEADER_SIZE, off_setup, off_offsets,
                       info.trigger_time64)
    bitmap = struct.pack("<IiiHHIIiiII", BITMAP_SIZE, info.width, info.height, 1,
                         info.bit_count, 0, info.image_bytes, 0, 0, 0, 1 << info.real_bpp)
    fps = int(info.fps)
    shutter_us = round(info.exposure_ns / 1000)
    post = max(0, min(n, info.last_image_no + 1))
    text = info.description.encode("utf-8")
    values = {
        "frame_rate_16": min(fps, 0xFFFF), "shutter_16": min(shutter_us, 0xFFFF),
        "post_trigger_16": min(post, 0xFFFF), "description_old": text[:120], "mark": b"ST",
        "length": SETUP_LENGTH, "first_image": info.first_image_no, "image_count": n,
        "im_width": info.width, "im_height": info.height, "frame_rate": fps,
        "shutter": shutter_us, "post_trigger": post, "enable_color": 0,
        "software_version": info.software_version, "cfa": 0, "real_bpp": info.real_bpp,
        "shutter_ns": info.exposure_ns, "im_width_acq": info.width,
        "im_height_acq": info.height, "description": text[:4095], "black_level": 0,
        "white_level": (1 << info.real_bpp) - 1,
    }  # fmt: skip
    setup = bytearray(SETUP_LENGTH)
    for name, value in values.items():
        off, fmt = _SETUP[name]
        struct.pack_into("<" + fmt, setup, off, value)
    times = np.array(_image_times(info), dtype="<u8")
    exposure = min(round(info.exposure_ns * 1e-9 * TIME64_UNIT), 2**32 - 1)
    tags = (struct.pack("<IHH", 8 + 8 * n, TAG_IMAGE_TIME, 1) + times.tobytes()
            + struct.pack("<IHH", 8 + 4 * n, TAG_EXPOSURE, 0)
            + np.full(n, exposure, "<u4").tobytes())
    offsets = first_image + image_block_size(info, annotation_bytes) * np.arange(n,
                                                                                 dtype="<i8")
    out = head + bitmap + bytes(setup) + tags + offsets.astype("<i8").tobytes()
    assert len(out) == first_image and off_tags == off_setup + len(setup)
    return out


def cine_image(frame: np.ndarray, info: CineInfo, annotation: bytes = b"",
               annotation_bytes: int | None = None) -> bytes:
    """One stored image: annotation size, annotation, image size, pixels rows bottom-up.

    Parameters
    ----------
    frame : numpy.ndarray, shape (height, width)
        ``uint8`` for an 8-bit file, ``uint16`` for a 16-bit one, row 0 at the top of the
        picture (OpenCV convention), values at most 2**real_bpp − 1.
    info : CineInfo
    annotation : bytes
        The image's annotation, zero-padded to ``annotation_bytes`` (default: its length).

    Raises
    ------
    ValueError
        Wrong shape or type, a value beyond the real bit depth, or too long an annotation.
    """
    frame = np.asarray(frame)
    if frame.shape != (info.height, info.width):
        raise ValueError(f"frame of shape {frame.shape}, the file holds "
                         f"{info.height}×{info.width} (rows × columns) images")
    want = np.uint8 if info.bit_count == 8 else np.uint16
    if frame.dtype != want:
        raise ValueError(f"a {info.bit_count}-bit .cine takes {np.dtype(want).name} frames, "
                         f"not {frame.dtype}")
    top = (1 << info.real_bpp) - 1
    if info.real_bpp < info.bit_count and frame.size and int(frame.max()) > top:
        raise ValueError(f"pixel value {int(frame.max())} beyond the real bit depth "
                         f"{info.real_bpp} (at most {top})")
    size = len(annotation) if annotation_bytes is None else annotation_bytes
    if len(annotation) > size:
        raise ValueError(f"annotation of {len(annotation)} bytes, at most {size}")
    pixels = np.ascontiguousarray(frame[::-1]).astype(info.dtype, copy=False).tobytes()
    return (struct.pack("<I", 8 + size) + annotation.ljust(size, b"\0")
            + struct.pack("<I", len(pixels)) + pixels)


class CineWriter:
    """Write an uncompressed grey ``.cine``, one frame at a time, atomically.

    The header promises ``info.image_count`` images, so that many must be written; the file
    appears under its name only when the writer is closed without error after the last one
    (it is written as ``.NAME.partial.cine`` until then). Use as a context manager.

    Parameters
    ----------
    path : path-like
    info : CineInfo
    annotation_bytes : int
        Room for each image's annotation (:meth:`write`).
    """

    def __init__(self, path: str | os.PathLike, info: CineInfo, annotation_bytes: int = 0):
        self.path = Path(path)
        self.info = info
        self.annotation_bytes = int(annotation_bytes)
        self.tmp = self.path.with_name(f".{self.path.stem}.partial{self.path.suffix}")
        self.n = 0
        head = cine_header(info, self.annotation_bytes)
        self._f = open(self.tmp, "wb")
        self._f.write(head)

    def write(self, frame: np.ndarray, annotation: bytes = b"") -> None:
        """Append the next image (:func:`cine_image`)."""
        if self.n >= self.info.image_count:
            raise ValueError(f"{self.path}: the header holds {self.info.image_count} images; "
                             "no more can be written")
        self._f.write(cine_image(frame, self.info, annotation, self.annotation_bytes))
        self.n += 1

    def close(self, ok: bool = True) -> None:
        """Finish the file (``ok``) or remove it."""
        if self._f is None:
            return
        self._f.close()
        self._f = None
        if ok and self.n != self.info.image_count:
            self.tmp.unlink(missing_ok=True)
            raise ValueError(f"{self.path}: {self.n} images written, the header promises "
                             f"{self.info.image_count}")
        if not ok:
            self.tmp.unlink(missing_ok=True)
            return
        os.replace(self.tmp, self.path)

    def __enter__(self) -> CineWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(ok=exc_type is None)


def write_cine(path: str | os.PathLike, frames: Iterable[np.ndarray], info: CineInfo) -> Path:
    """Write ``frames`` (``info.image_count`` of them) as a ``.cine`` (:class:`CineWriter`)."""
    with CineWriter(path, info) as w:
        for f in frames:
            w.write(f)
    return Path(path)


# --------------------------------------------------------------------------------------------
# Reading


def parse_cine_header(data: bytes, name: str = ".cine",
                      file_size: int | None = None) -> CineInfo:
    """What the first bytes of a ``.cine`` say: header, bitmap header and setup.

    A setup field counts only when the setup's length covers it (older software versions
    wrote shorter setups): the frame rate falls back to ``FrameRate16``, the exposure to
    ``Shutter`` (µs), the real bit depth to the stored one.

    Parameters
    ----------
    data : bytes
        The file's start: up to the end of its setup (:data:`MAX_HEADER_BYTES` is enough).
    name : str
        Named in errors.
    file_size : int, optional
        The whole file's size (bytes). When given, the header's counts and offsets must fit
        in it: at least one image, no more than the recording's total, the image offsets
        (8 bytes per image) within the file, the bitmap header and the setup starting
        inside it. A damaged header would otherwise make a reader loop over billions of
        images.

    Raises
    ------
    InputError
        Not a ``.cine``, or a header too short or inconsistent to read, or (with
        ``file_size``) one that claims more than the file holds.
    """
    if len(data) < HEADER_SIZE or data[:2] != b"CI":
        raise InputError(f"{name}: not a Phantom .cine (no CINEFILEHEADER)")
    (_, _, _, _, _, total, first_no, count, off_bitmap, off_setup, off_offsets,
     trigger) = struct.unpack_from("<2sHHHiIiIIIIQ", data)
    if file_size is not None:
        if count == 0:
            raise InputError(f"{name}: the .cine holds no images")
        if count > total:
            raise InputError(f"{name}: damaged .cine (its header claims {count} images of a "
                             f"recording of {total})")
        if off_offsets + 8 * count > file_size or max(off_bitmap, off_setup) >= file_size:
            raise InputError(f"{name}: damaged .cine (its header claims {count} images, more "
                             f"than its {file_size} bytes hold)")
    if off_bitmap + BITMAP_SIZE > len(data):
        raise InputError(f"{name}: damaged .cine (no bitmap header at byte {off_bitmap})")
    _, width, height, _, bit_count, _, _, _, _, _, _ = struct.unpack_from("<IiiHHIIiiII", data,
                                                                          off_bitmap)
    setup = data[off_setup:] if off_setup < len(data) else b""
    length = struct.unpack_from("<H", setup, 142)[0] if len(setup) >= 144 else 0
    setup = setup[:length]

    def field(key, default=None):
        off, fmt = _SETUP[key]
        size = struct.calcsize("<" + fmt)
        if off + size > len(setup):
            return default
        return struct.unpack_from("<" + fmt, setup, off)[0]

    fps = field("frame_rate") or field("frame_rate_16") or 0
    shutter_ns = field("shutter_ns") or 1000 * (field("shutter") or field("shutter_16") or 0)
    real_bpp = field("real_bpp") or bit_count
    text = field("description", b"") or b""
    return CineInfo(width=int(width), height=abs(int(height)), bit_count=int(bit_count),
                    real_bpp=int(real_bpp), fps=float(fps), exposure_ns=int(shutter_ns),
                    first_image_no=int(first_no), image_count=int(count),
                    trigger_time64=int(trigger),
                    description=text.split(b"\0", 1)[0].decode("utf-8", "replace"),
                    software_version=int(field("software_version", 0) or 0))


def read_cine_info(path: str | os.PathLike) -> CineInfo:
    """:func:`parse_cine_header` of a file, its counts and offsets checked against the
    file's size.

    Raises
    ------
    InputError
        The file is missing, unreadable, not a readable ``.cine`` header, or a header that
        claims more images than the file holds.
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_HEADER_BYTES)
            size = os.fstat(f.fileno()).st_size
    except FileNotFoundError:
        raise InputError(f"{path}: movie file not found") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    return parse_cine_header(data, str(path), file_size=size)
