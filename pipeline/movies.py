"""Movie files: one camera's frames as a lossless video or a folder of numbered images.

Writers stream frame by frame (memory stays bounded) and finish atomically: frames go to a
temporary name that is renamed when the writer is closed without error, so an interrupted run
never leaves a movie that looks complete.

Frames are 2D ``uint8`` (or ``uint16``) arrays, row 0 at the top (OpenCV convention).
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from .errors import InputError

__all__ = ["IMAGE_SUFFIXES", "VIDEO_SUFFIXES", "FrameWriter", "iter_frames"]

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


def _numbered_images(folder: Path) -> list[Path]:
    files = [p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES]
    if not files:
        raise InputError(f"{folder}: no .png/.tif/.bmp frames in this folder")

    def key(p: Path):
        digits = "".join(ch for ch in p.stem if ch.isdigit())
        return (int(digits) if digits else -1, p.name)

    return sorted(files, key=key)


def iter_frames(path: str | os.PathLike) -> Iterator[np.ndarray]:
    """Frames of a video file or a folder of numbered images, one at a time, as 2D arrays.

    Color frames are converted to grayscale; image bit depth is kept.
    """
    path = Path(path)
    if path.is_dir():
        for f in _numbered_images(path):
            img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
            if img is None:
                raise InputError(f"{f}: unreadable image")
            yield img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        return
    if not path.exists():
        raise InputError(f"{path}: movie file not found")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise InputError(f"{path}: OpenCV cannot open this video")
    try:
        cap.set(cv2.CAP_PROP_CONVERT_RGB, 0)
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            if frame.ndim == 3:
                frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
            yield frame
    finally:
        cap.release()
