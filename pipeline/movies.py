"""Movie files: one camera's frames as a lossless video or a folder of numbered images.

Writers stream frame by frame (memory stays bounded) and finish atomically: frames go to a
temporary name that is renamed when the writer is closed without error, so an interrupted run
never leaves a movie that looks complete.

Frames are 2D ``uint8`` (or ``uint16``) arrays, row 0 at the top (OpenCV convention).
"""

from __future__ import annotations

import os
import re
import shutil
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from .cinefile import read_cine_info
from .errors import InputError

__all__ = [
    "IMAGE_SUFFIXES",
    "VIDEO_SUFFIXES",
    "CameraReader",
    "CineReader",
    "FolderReader",
    "FrameWriter",
    "VideoReader",
    "iter_frames",
    "open_camera",
]

IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".bmp")
VIDEO_SUFFIXES = (".avi", ".mkv", ".mov", ".mp4")

#: Frame rate written in video containers. Containers cannot hold high-speed rates reliably
#: (AVI fails at 8000 fps), so the true rate lives in movie.toml.
CONTAINER_FPS = 30.0


class FrameWriter:
    """Write one camera's frames to ``path``: a video (``.avi``, FFV1 lossless) or a folder.

    Use as a context manager; the output appears under its final name only on success.

    Parameters
    ----------
    path : path-like
        ``NAME.avi`` (FFV1) or a folder ``NAME/`` of ``000000.png`` files.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.tmp = self.path.with_name(f".{self.path.stem}.partial{self.path.suffix}")
        self.video = self.path.suffix.lower() in VIDEO_SUFFIXES
        self._writer = None
        self.n = 0
        if self.tmp.exists():
            shutil.rmtree(self.tmp) if self.tmp.is_dir() else self.tmp.unlink()
        if not self.video:
            self.tmp.mkdir(parents=True)

    def write(self, frame: np.ndarray) -> None:
        frame = np.asarray(frame)
        if frame.ndim != 2:
            raise ValueError(f"frames must be 2D grayscale arrays, got shape {frame.shape}")
        if self.video:
            if frame.dtype != np.uint8:
                raise ValueError("video frames must be uint8 (use an image folder for 16 bit)")
            if self._writer is None:
                h, w = frame.shape
                if h % 2 or w % 2:
                    # OpenCV's FFV1 writer drops the odd row or column without a word
                    raise ValueError(f"{self.path}: a video needs an even image size, not "
                                     f"{w}×{h} (write an image folder instead)")
                self._writer = cv2.VideoWriter(str(self.tmp), cv2.VideoWriter_fourcc(*"FFV1"),
                                               CONTAINER_FPS, (w, h), isColor=False)
                if not self._writer.isOpened():
                    raise OSError(f"{self.path}: cannot open an FFV1 video writer")
            self._writer.write(frame)
        else:
            ok = cv2.imwrite(str(self.tmp / f"{self.n:06d}.png"), frame)
            if not ok:
                raise OSError(f"{self.path}: cannot write frame {self.n}")
        self.n += 1

    def close(self, ok: bool = True) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None
        if not ok:
            if self.tmp.is_dir():
                shutil.rmtree(self.tmp, ignore_errors=True)
            else:
                self.tmp.unlink(missing_ok=True)
            return
        if self.path.exists():
            shutil.rmtree(self.path) if self.path.is_dir() else self.path.unlink()
        if self.video and not self.tmp.exists():  # no frame written
            raise OSError(f"{self.path}: no frames were written")
        os.replace(self.tmp, self.path)

    def __enter__(self) -> FrameWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(ok=exc_type is None)


_LAST_NUMBER = re.compile(r"(\d+)(?!.*\d)")


def _numbered_images(folder: Path) -> tuple[list[Path], int]:
    """A folder's frames in order of the number in their names (its last run of digits:
    ``xy_000123.png`` is frame 123), and the first frame's number.

    Raises
    ------
    InputError
        No images, an image without a number, two images with one number, or a gap in the
        numbers (each named).
    """
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES
                   and not p.name.startswith("."))
    if not files:
        raise InputError(f"{folder}: no .png/.tif/.bmp frames in this folder")
    numbered = {}
    for p in files:
        m = _LAST_NUMBER.search(p.stem)
        if m is None:
            raise InputError(f"{p}: no frame number in the file name (frames must be numbered, "
                             "e.g. 000123.png)")
        n = int(m.group(1))
        if n in numbered:
            raise InputError(f"{folder}: frame {n} twice ({numbered[n].name}, {p.name})")
        numbered[n] = p
    numbers = sorted(numbered)
    gaps = np.flatnonzero(np.diff(numbers) != 1)
    if len(gaps):
        lost = numbers[gaps[0]] + 1
        n_lost = sum(numbers[i + 1] - numbers[i] - 1 for i in gaps)
        raise InputError(f"{folder}: frame {lost} is missing (frames {numbers[0]}..{numbers[-1]}"
                         f", {n_lost} missing in all)")
    return [numbered[n] for n in numbers], numbers[0]


def iter_frames(path: str | os.PathLike) -> Iterator[np.ndarray]:
    """Frames of a movie file or image folder, one at a time (:func:`open_camera`)."""
    with open_camera(path) as reader:
        yield from reader


# --------------------------------------------------------------------------------------------
# Readers: random access and streaming, one camera at a time


class CameraReader:
    """One camera's frames with random access: ``len(r)``, ``r.read(i)``, ``iter(r)``.

    Frames are 2D arrays (``uint8`` or ``uint16``), row 0 at the top of the image (OpenCV
    convention), whatever the file stores. Subclasses: :class:`VideoReader`,
    :class:`FolderReader`, :class:`CineReader`; :func:`open_camera` picks one.

    Attributes
    ----------
    path : Path
    n_frames : int
    shape : (int, int)
        ``(height, width)``.
    dtype : numpy.dtype
    bit_depth : int
        Significant bits per pixel (12 for a 12-bit camera stored in 16 bits).
    fps : float or None
        The frame rate the file records, if it records one.
    first_frame : int
        The camera's number of the first frame: from the names of an image folder, the first
        image number of a ``.cine`` (counted from the trigger, negative before it), 0 for a
        video.
    exposure_us : float or None
        The exposure the file records (µs), if it records one.
    trigger_frame : int or None
        The camera's number of the frame at which it was triggered, if the file records a
        trigger: 0 for a ``.cine`` (Phantom numbers images from the trigger); None otherwise.
    trigger_time : str or None
        When the camera was triggered (ISO 8601 UTC), if the file says.
    """

    path: Path
    n_frames: int
    shape: tuple[int, int]
    dtype: np.dtype
    bit_depth: int
    fps: float | None = None
    first_frame: int = 0
    exposure_us: float | None = None
    trigger_frame: int | None = None
    trigger_time: str | None = None

    @property
    def last_frame(self) -> int:
        """The camera's number of the last frame."""
        return self.first_frame + self.n_frames - 1

    def describe(self) -> dict:
        """What the file says about its frames, for ``reconstruction.json``: ``file``,
        ``first_frame``, ``frames``, ``fps``, ``exposure_us``, ``bit_depth``,
        ``trigger_time`` (None where the file does not say)."""
        return {"file": self.path.name, "first_frame": int(self.first_frame),
                "frames": int(self.n_frames), "fps": self.fps, "exposure_us": self.exposure_us,
                "bit_depth": int(self.bit_depth), "trigger_time": self.trigger_time}

    def __len__(self) -> int:
        return self.n_frames

    def read(self, i: int) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def __iter__(self) -> Iterator[np.ndarray]:
        for i in range(self.n_frames):
            yield self.read(i)

    #: Whether any frame can be read quickly (a video file must be decoded from its start).
    random_access: bool = True

    def sample(self, indices) -> list[np.ndarray]:
        """Frames at ``indices`` (sorted, unique)."""
        return [self.read(int(i)) for i in indices]

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _check(self, i: int) -> int:
        if not 0 <= i < self.n_frames:
            raise IndexError(f"{self.path}: frame {i} out of range 0..{self.n_frames - 1}")
        return i

    def _bad(self, i: int, what: str) -> InputError:
        return InputError(f"{self.path}: {what} at frame {i} of {self.n_frames} "
                          "(truncated or damaged file?)")


class VideoReader(CameraReader):
    """Any video OpenCV reads (FFV1/PNG-in-AVI from ``hullrec generate``, MJPEG, H.264...).

    Sequential reads are fast; a jump backwards or far forwards makes OpenCV decode from the
    start, so :meth:`sample` reads sequentially and callers should sample near the start.
    """

    random_access = False

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        if not self.path.is_file():
            raise InputError(f"{self.path}: movie file not found")
        self._cap = cv2.VideoCapture(str(self.path))
        if not self._cap.isOpened():
            raise InputError(f"{self.path}: OpenCV cannot open this video")
        self._cap.set(cv2.CAP_PROP_CONVERT_RGB, 0)
        self.n_frames = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT))
        self._next = 0
        first = self._grab(0)
        if first is None or self.n_frames <= 0:
            self.close()
            raise InputError(f"{self.path}: no readable frame (empty or damaged video)")
        self.shape, self.dtype = first.shape, first.dtype
        self.bit_depth = 8 * first.dtype.itemsize
        self._cache = (0, first)

    def _grab(self, i: int) -> np.ndarray | None:
        if i != self._next:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, i)
        ok, frame = self._cap.read()
        self._next = i + 1
        if not ok:
            self._next = -1
            return None
        if frame.ndim == 3:
            frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        return frame

    def read(self, i: int) -> np.ndarray:
        i = self._check(int(i))
        if self._cache[0] == i:
            return self._cache[1]
        return self._decode(i)

    def _decode(self, i: int) -> np.ndarray:
        """Frame ``i`` decoded (seeking only if the decoder is elsewhere), and cached."""
        frame = self._grab(i)
        if frame is None:
            raise self._bad(i, "cannot decode the frame")
        if frame.shape != self.shape:
            raise self._bad(i, f"frame size changes to {frame.shape}")
        self._cache = (i, frame)
        return frame

    def sample(self, indices) -> list[np.ndarray]:
        want = sorted({int(i) for i in indices})
        if not want:
            return []
        for i in want:
            self._check(i)
        if self._next < 0 or self._next > want[0]:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            self._next = 0
        targets, out = set(want), []
        for i in range(self._next, want[-1] + 1):
            if i in targets:
                # decoded, not taken from the cache: that would leave the decoder where it
                # is, and every later frame would come one early
                out.append(self._decode(i))
            elif not self._cap.grab():
                raise self._bad(i, "cannot decode the frame")
            else:
                self._next = i + 1
        return out

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None


class FolderReader(CameraReader):
    """A folder of numbered images (``.png``, ``.tif``, ``.bmp``), 8 or 16 bit."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.files, self.first_frame = _numbered_images(self.path)
        self.n_frames = len(self.files)
        first = self.read(0)
        self.shape, self.dtype = first.shape, first.dtype
        self.bit_depth = 8 * first.dtype.itemsize

    def read(self, i: int) -> np.ndarray:
        i = self._check(int(i))
        f = self.files[i]
        img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise InputError(f"{f}: unreadable image")
        if img.ndim == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        if hasattr(self, "shape") and img.shape != self.shape:
            raise InputError(f"{f}: image size {img.shape} differs from the first frame's "
                             f"{self.shape}")
        return img


def _bounded_cine(pims):
    """pims' Cine reader whose walk through the header's tagged blocks ends: a damaged block
    of size 0 that claims another block after it would otherwise loop for ever."""

    class BoundedCine(pims.Cine):
        def _read_tagged_blocks(self):
            start, end = self.off_setup + self.setup_length, self.off_image_offsets
            if not start < end:
                return None
            found, offset = {}, 0
            while True:
                size, more = self._read_tag_block(offset, found)
                if not more:
                    return found
                if size <= 0 or start + offset + size >= end:
                    raise ValueError("damaged tagged blocks in the header")
                offset += size

    return BoundedCine


class CineReader(CameraReader):
    """A Phantom ``.cine`` file through pims (mono 8/16-bit and packed 10/12-bit).

    Phantom stores rows bottom-up; pims returns them top-down, which is the orientation used
    here (row 0 = top of the image as the camera software shows it). The header gives
    (:func:`pipeline.cinefile.read_cine_info`) ``first_frame`` (the first image number,
    counted from the trigger), ``fps``, ``exposure_us``, ``bit_depth`` (the camera's real bit
    depth, ``RealBPP``: 12 for 12-bit data in 16-bit words), ``trigger_time`` and
    ``trigger_frame`` (0). Pinned by a test on a real file.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        if not self.path.is_file():
            raise InputError(f"{self.path}: movie file not found")
        try:
            import pims
        except ImportError:
            raise InputError(f"{self.path}: reading .cine needs pims "
                             "(pip install 'hullrec[cine]')") from None
        header = read_cine_info(self.path)  # counts and offsets checked against the size
        try:
            self._cine = _bounded_cine(pims)(str(self.path))
            self.n_frames = len(self._cine)
            w, h = self._cine.frame_shape
        except Exception as exc:  # pims raises bare errors on damaged headers
            raise InputError(f"{self.path}: not a readable Phantom .cine ({exc})") from None
        if self.n_frames <= 0:
            raise InputError(f"{self.path}: the .cine holds no frames")
        # a damaged header can claim more or larger images than the file holds
        size = self.path.stat().st_size
        try:
            locs = np.asarray(self._cine.image_locations, dtype=np.int64)
        except (AttributeError, TypeError, ValueError, OverflowError):
            locs = np.array([-1])
        if len(locs) != self.n_frames or locs.min() < 0 or locs.max() >= size or \
                int(w) * int(h) <= 0 or int(w) * int(h) > size:
            self.close()
            raise InputError(f"{self.path}: damaged .cine (its header claims {self.n_frames} "
                             f"images of {w}×{h} px, more than its {size} bytes hold)")
        self.shape = (int(h), int(w))
        self.dtype = np.dtype(self._cine.pixel_type)
        bpp = header.real_bpp
        self.bit_depth = bpp if 0 < bpp <= 8 * self.dtype.itemsize else 8 * self.dtype.itemsize
        self.fps = header.fps if header.fps > 0 else None
        self.exposure_us = header.exposure_us if header.exposure_ns > 0 else None
        self.first_frame = header.first_image_no
        self.trigger_frame = 0
        try:
            self.trigger_time = header.trigger_time
        except (OverflowError, OSError, ValueError):  # a damaged time: not worth a failure
            self.trigger_time = None
        first = self.read(0)
        if first.ndim != 2:
            raise InputError(f"{self.path}: colour .cine files are not supported")

    def read(self, i: int) -> np.ndarray:
        i = self._check(int(i))
        try:
            frame = np.asarray(self._cine.get_frame(i))
        except Exception as exc:
            raise self._bad(i, f"cannot read the frame ({exc})") from None
        if frame.shape != self.shape:
            raise self._bad(i, f"frame has shape {frame.shape}")
        return frame

    def close(self) -> None:
        cine = getattr(self, "_cine", None)
        if cine is not None:
            cine.close()
            self._cine = None


def open_camera(path: str | os.PathLike) -> CameraReader:
    """Open one camera's movie: ``.cine``, a video file, or a folder of numbered images."""
    path = Path(path)
    if path.is_dir():
        return FolderReader(path)
    if path.suffix.lower() == ".cine":
        return CineReader(path)
    return VideoReader(path)
