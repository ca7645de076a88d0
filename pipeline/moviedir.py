"""Movie directories (docs/conventions.md): camera files matched to a calibration, and
``movie.toml``.

::

    MOVIE/
      movie.toml         # fps, onset_frame, pulse_ms, cameras, notes (all optional)
      calibration.toml   # or in the parent (experiment) folder, or given explicitly
      xy.cine  xz.cine  yz.cine   # or NAME_anything.EXT, any OpenCV video, or a folder NAME/

Nothing here reads frames beyond the first: :func:`open_movie` checks that every camera file
opens and that the cameras agree on the frame rate and on the numbers of their frames (a few
extra frames of one camera, within a tolerance, are cropped: :func:`common_frames`), and
settles the onset (:func:`resolve_onset`), so a bad movie fails before any work.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from calibration import Calibration, CalibrationError, read_calibration, read_hedrick_csv
from calibration.io import read_toml

from .errors import InputError
from .movies import IMAGE_SUFFIXES, VIDEO_SUFFIXES, CameraReader, open_camera

__all__ = ["FrameRange", "Movie", "MovieInfo", "camera_fps", "common_frames",
           "find_camera_files", "is_movie_dir", "onset_note", "open_movie", "read_movie_toml",
           "resolve_onset"]

log = logging.getLogger(__name__)

MOVIE_SUFFIXES = (".cine", *VIDEO_SUFFIXES)
#: The keys ``movie.toml`` may hold (anything else is a typo, and an error).
MOVIE_KEYS = ("fps", "onset_frame", "pulse_ms", "cameras", "notes")
DEFAULT_FPS = 8000.0
DEFAULT_PULSE_MS = 5.8


@dataclass(frozen=True)
class MovieInfo:
    """The contents of ``movie.toml``, with the defaults of docs/conventions.md.

    Attributes
    ----------
    fps : float or None
        Frames per second; None when the file does not say (the camera file's own rate, or
        8000, is then used).
    onset_frame : int or None
        The camera frame number of the perturbation onset (t = 0); None when the file does
        not say (the trigger, else the first frame, is then used: :func:`resolve_onset`).
    pulse_ms : float
    cameras : tuple of str or None
        Column order of a Hedrick-style coefficient CSV.
    notes : str
    """

    fps: float | None = None
    onset_frame: int | None = None
    pulse_ms: float = DEFAULT_PULSE_MS
    cameras: tuple[str, ...] | None = None
    notes: str = ""


def read_movie_toml(path: str | os.PathLike) -> MovieInfo:
    """Read ``movie.toml`` (all keys optional; a missing file gives the defaults)."""
    path = Path(path)
    if not path.exists():
        return MovieInfo()
    doc = read_toml(path, InputError, "movie.toml")
    unknown = sorted(set(doc) - set(MOVIE_KEYS))
    if unknown:
        raise InputError(f"{path}: unknown key(s) {', '.join(unknown)} "
                         f"(known: {', '.join(MOVIE_KEYS)})")

    def number(key, default, kind=float, zero_ok=True, signed=False):
        if key not in doc:
            return default
        v = doc[key]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise InputError(f"{path}: {key} must be a{'n integer' if kind is int else ' number'}"
                             f", got {v!r}")
        if not math.isfinite(v):
            raise InputError(f"{path}: {key} must be a finite number, got {v!r}")
        if kind is int and v != int(v):
            raise InputError(f"{path}: {key} must be an integer, got {v!r}")
        if not signed and (v < 0 or (v == 0 and not zero_ok)):
            raise InputError(f"{path}: {key} must be {'≥ 0' if zero_ok else 'positive'}, "
                             f"got {v!r}")
        return kind(v)

    cams = doc.get("cameras")
    if cams is not None and (not isinstance(cams, list) or
                             not all(isinstance(c, str) for c in cams)):
        raise InputError(f"{path}: cameras must be a list of names, got {cams!r}")
    return MovieInfo(
        fps=number("fps", None, zero_ok=False),
        onset_frame=number("onset_frame", None, int, signed=True),
        pulse_ms=number("pulse_ms", DEFAULT_PULSE_MS),
        cameras=tuple(cams) if cams else None,
        notes=str(doc.get("notes", "")),
    )


def _camera_entries(folder: Path, min_images: int = 1) -> list[Path]:
    """The entries of a folder that can hold a camera's frames: movie files, and folders of
    at least ``min_images`` images (hidden entries left out), sorted."""
    def images(p: Path) -> int:
        return sum(q.suffix.lower() in IMAGE_SUFFIXES for q in p.iterdir())

    return sorted(p for p in folder.iterdir() if not p.name.startswith(".") and (
        (p.is_file() and p.suffix.lower() in MOVIE_SUFFIXES) or
        (p.is_dir() and images(p) >= min_images)))


def _camera_name(entry: Path) -> str:
    return entry.stem if entry.is_file() else entry.name


def _candidates(folder: Path, name: str) -> list[Path]:
    return [p for p in _camera_entries(folder)
            if _camera_name(p) == name or _camera_name(p).startswith(f"{name}_")]


def find_camera_files(folder: str | os.PathLike, names) -> dict[str, Path]:
    """Match camera names to files: ``NAME.EXT``, ``NAME_anything.EXT`` or a folder ``NAME/``.

    Raises
    ------
    InputError
        A camera with no file, or with several.
    """
    folder = Path(folder)
    found = {}
    for name in names:
        c = _candidates(folder, name)
        exact = [p for p in c if (p.stem if p.is_file() else p.name) == name]
        c = exact or c
        if not c:
            raise InputError(f"{folder}: no movie file for camera {name!r} (expected "
                             f"{name}.cine, {name}_*.avi, {name}/ ...)")
        if len(c) > 1:
            raise InputError(f"{folder}: several movie files for camera {name!r}: "
                             + ", ".join(p.name for p in c))
        found[name] = c[0]
    return found


def is_movie_dir(path: str | os.PathLike) -> bool:
    """Whether a folder looks like a movie directory: ``movie.toml``, camera movie files, or
    two or more folders of numbered images."""
    path = Path(path)
    if not path.is_dir():
        return False
    if (path / "movie.toml").is_file():
        return True
    entries = _camera_entries(path)
    if any(p.is_file() for p in entries):
        return True
    return len(entries) >= 2  # cameras as folders of numbered images: two or more


def _find_calibration(movie: Path, info: MovieInfo, explicit) -> tuple[Calibration, Path]:
    if explicit is not None:
        places = [Path(explicit)]
    else:
        places = [movie / "calibration.toml", movie.parent / "calibration.toml",
                  movie / "calibration.csv", movie.parent / "calibration.csv"]
    for p in places:
        if not p.is_file():
            continue
        try:
            if p.suffix.lower() == ".csv":
                if info.cameras is None:
                    raise InputError(f"{p}: a coefficient CSV needs the camera order "
                                     f"(cameras = [...] in {movie / 'movie.toml'})")
                calib = read_hedrick_csv(p, names=info.cameras)
            else:
                calib = read_calibration(p)
        except CalibrationError as exc:
            raise InputError(str(exc)) from None
        return calib, p
    if explicit is not None:
        raise InputError(f"{explicit}: calibration file not found")
    raise InputError(f"{movie}: no calibration.toml here or in {movie.parent} "
                     "(give --calibration)")


@dataclass(frozen=True)
class FrameRange:
    """The frames every camera of a movie holds (:func:`common_frames`).

    Attributes
    ----------
    first : int
        The camera frame number of the movie's first frame.
    n_frames : int
    cropped : dict of str to (int, int)
        Per camera that holds more, the frames left out at the start and at the end.
    """

    first: int
    n_frames: int
    cropped: dict = field(default_factory=dict)

    @property
    def last(self) -> int:
        return self.first + self.n_frames - 1


def common_frames(ranges: dict, max_mismatch: int = 0, where: str = "movie") -> FrameRange:
    """The frame numbers every camera holds, when the cameras agree closely enough.

    Parameters
    ----------
    ranges : dict of str to (int, int)
        Per camera (its file's name, as errors name it): the number of its first frame and
        its frame count.
    max_mismatch : int
        How many frames a camera may hold beyond the common range at either end (first
        frame numbers may differ by this much, and so may last ones); those frames are
        cropped.
    where : str
        Named in errors (the movie directory).

    Raises
    ------
    InputError
        The first or last frame numbers differ by more than ``max_mismatch``; the message
        names every camera with its numbers.
    """
    first = {n: int(f) for n, (f, _) in ranges.items()}
    last = {n: int(f) + int(c) - 1 for n, (f, c) in ranges.items()}
    allowed = (f"they may differ by at most {max_mismatch} frame(s) "
               "(hullrec process --max-frame-mismatch)")
    if max(first.values()) - min(first.values()) > max_mismatch:
        raise InputError(f"{where}: cameras start at different frame numbers: "
                         + ", ".join(f"{n} {f}" for n, f in first.items()) + f"; {allowed}")
    if max(last.values()) - min(last.values()) > max_mismatch:
        raise InputError(f"{where}: cameras have different frame counts: "
                         + ", ".join(f"{n} {c} (frames {first[n]}..{last[n]})"
                                     for n, (_, c) in ranges.items()) + f"; {allowed}")
    lo, hi = max(first.values()), min(last.values())
    if hi < lo:
        raise InputError(f"{where}: the cameras hold no frame in common")
    cropped = {n: (lo - first[n], last[n] - hi) for n in ranges
               if (lo - first[n], last[n] - hi) != (0, 0)}
    return FrameRange(first=lo, n_frames=hi - lo + 1, cropped=cropped)


def camera_fps(rates: dict, where: str = "movie") -> float | None:
    """The frame rate the camera files record (None when none records one).

    Parameters
    ----------
    rates : dict of str to float or None
        Per camera (its file's name), the rate its file records (frames per second).

    Raises
    ------
    InputError
        Two files record different rates; the message names every camera and its rate.
    """
    known = {n: float(r) for n, r in rates.items() if r}
    if len(set(known.values())) > 1:
        raise InputError(f"{where}: cameras record different frame rates: "
                         + ", ".join(f"{n} {r:g} fps" for n, r in known.items()))
    return next(iter(known.values()), None)


#: Where a movie's onset came from (``summary.json`` ``onset_source``).
ONSET_SOURCES = ("movie.toml", "trigger", "first-frame")


def resolve_onset(given: int | None, trigger: int | None, frames: FrameRange,
                  toml: str = "movie.toml") -> tuple[int, str]:
    """The onset frame (a camera frame number) and where it came from.

    ``movie.toml``'s ``onset_frame`` when given (``"movie.toml"``); else the frame at which
    the cameras were triggered, when their files record one (``"trigger"``: frame 0 of a
    ``.cine``); else the movie's first frame (``"first-frame"``).

    Raises
    ------
    InputError
        The onset is not among the movie's frames.
    """
    span = f"{frames.first}..{frames.last}"
    if given is not None:
        if not frames.first <= given <= frames.last:
            raise InputError(f"{toml}: onset_frame {given} is not among the movie's frames "
                             f"({span})")
        return int(given), "movie.toml"
    if trigger is not None:
        if not frames.first <= trigger <= frames.last:
            raise InputError(f"{toml}: no onset_frame, and the cameras' trigger (frame "
                             f"{trigger}) is not among the recorded frames ({span}); give "
                             "onset_frame in movie.toml")
        return int(trigger), "trigger"
    return frames.first, "first-frame"


def onset_note(onset: int, source: str, frames: FrameRange) -> str | None:
    """A word on how ``movie.toml``'s ``onset_frame`` was read, when that matters.

    ``onset_frame`` is a camera frame number; older versions of hullrec read it as a 0-based
    frame index, and the two agree only when the movie's first frame is number 0. For a
    movie whose frames are numbered otherwise (a ``.cine``, an image folder starting at 1)
    and whose onset comes from ``movie.toml``, the note says which numbering was used and
    what the old reading would have been, so that an old ``movie.toml`` does not silently
    change meaning.

    Returns
    -------
    str or None
        The note (one sentence), or None when the onset does not come from ``movie.toml`` or
        the movie's first frame is number 0.
    """
    if source != "movie.toml" or frames.first == 0:
        return None
    return (f"onset_frame {onset} is read as a camera frame number (this movie's frames are "
            f"numbered {frames.first}..{frames.last}, not from 0); read as a 0-based frame "
            f"index, as older hullrec versions read it, it would be camera frame "
            f"{frames.first + onset}")


@dataclass
class Movie:
    """An opened movie directory: readers for every camera of the calibration, and metadata.

    Use as a context manager (closes the readers).

    Attributes
    ----------
    path : Path
    name : str
        The folder name; outputs go to ``OUT/NAME/``.
    info : MovieInfo
    calibration : Calibration
        As read (its own frame; use :func:`calibration.to_z_up` for the lab frame).
    calibration_path : Path
    readers : dict of str to CameraReader
        In calibration order.
    fps : float
        ``movie.toml``'s, else the camera files', else 8000.
    n_frames : int
        Frames every camera holds; frame ``i`` of the movie (``read(i)``) is the camera's
        frame number ``first_frame + i``.
    first_frame : int
        The camera frame number of the movie's first frame (negative before the trigger in
        a ``.cine``; 0 for a video).
    onset_frame : int
        The camera frame number of the onset (t = 0).
    onset_source : str
        ``"movie.toml"``, ``"trigger"`` or ``"first-frame"`` (:func:`resolve_onset`).
    onset_note : str or None
        :func:`onset_note`: how ``movie.toml``'s ``onset_frame`` was read, for a movie whose
        first frame is not number 0 (logged as a warning when the movie is opened).
    cropped : dict of str to (int, int)
        Cameras whose extra frames were left out: frames dropped at the start and at the end.
    """

    path: Path
    name: str
    info: MovieInfo
    calibration: Calibration
    calibration_path: Path
    readers: dict[str, CameraReader] = field(default_factory=dict)
    fps: float = DEFAULT_FPS
    n_frames: int = 0
    first_frame: int = 0
    onset_frame: int = 0
    onset_source: str = "first-frame"
    cropped: dict = field(default_factory=dict)
    onset_note: str | None = None

    @property
    def frame_numbers(self) -> np.ndarray:
        """The camera frame number of every frame of the movie, shape (n_frames,)."""
        return self.first_frame + np.arange(self.n_frames)

    def _skip(self, name: str) -> int:
        return self.cropped.get(name, (0, 0))[0]

    def close(self) -> None:
        for r in self.readers.values():
            r.close()

    def __enter__(self) -> Movie:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _check(self, i: int) -> int:
        if not 0 <= i < self.n_frames:
            raise IndexError(f"{self.path}: frame {i} out of range 0..{self.n_frames - 1}")
        return i

    def read(self, i: int) -> list:
        """Frame ``i`` of the movie (0-based, camera number ``first_frame + i``) of every
        camera, in calibration order.

        Raises
        ------
        IndexError
            ``i`` is not among the movie's frames ``0 … n_frames − 1``.
        """
        i = self._check(int(i))
        return [r.read(i + self._skip(n)) for n, r in self.readers.items()]

    def sample_at(self, indices) -> list[list]:
        """Frames ``indices`` of the movie (0-based, as :meth:`read`) of every camera.

        Each camera's frames are read in ascending order in one pass (a video decodes
        forward), each camera at its own offset when its extra frames were cropped
        (:attr:`cropped`).

        Parameters
        ----------
        indices : sequence of int
            Any order, repeats allowed.

        Returns
        -------
        list (per index, in the order given) of lists (per camera, calibration order) of
        2D arrays

        Raises
        ------
        IndexError
            An index not among the movie's frames.
        """
        want = [self._check(int(i)) for i in indices]
        uniq = sorted(set(want))
        per_cam = [r.sample([i + self._skip(n) for i in uniq]) for n, r in self.readers.items()]
        at = {i: k for k, i in enumerate(uniq)}
        return [[fs[at[i]] for fs in per_cam] for i in want]

    def sample(self, k: int, video_span: int = 512) -> tuple[np.ndarray, list[list]]:
        """About ``k`` frame sets spread through the movie, for the background model.

        Video files can only be read from their start, so for them the samples are spread
        over the first ``video_span`` frames; ``.cine`` files and image folders are sampled
        through the whole movie.

        Returns
        -------
        indices : numpy.ndarray of int
        frames : list (per index) of lists (per camera) of 2D arrays
        """
        span = self.n_frames
        if not all(r.random_access for r in self.readers.values()):
            span = min(span, max(video_span, k))
        idx = np.unique(np.linspace(0, span - 1, min(span, k)).round().astype(int))
        return idx, self.sample_at(idx)


#: Cameras a movie needs unless the user names the cameras to use.
MIN_CAMERAS = 3
#: A folder of this many images or more in a movie directory is a camera's frames.
MIN_STRAY_IMAGES = 3


def _select_cameras(path: Path, calib: Calibration, calib_path: Path,
                    cameras) -> Calibration:
    """The calibration's cameras to use: all of them (three or more, and every camera file
    of the movie calibrated), or those named."""
    if cameras is not None:
        names = tuple(cameras)
        unknown = [n for n in names if n not in calib.names]
        if unknown:
            raise InputError(f"{calib_path}: no camera {', '.join(map(repr, unknown))} "
                             f"(cameras: {', '.join(calib.names)})")
        if len(set(names)) < 2:
            raise InputError(f"{path}: at least two cameras are needed, got "
                             f"{', '.join(names)}")
        return Calibration(tuple(c for c in calib.cameras if c.name in names), up=calib.up,
                           units=calib.units)
    # a movie file, or a folder of frames (a few images, such as a plot, do not count)
    ours = {p for n in calib.names for p in _candidates(path, n)}
    stray = [p.name for p in _camera_entries(path, min_images=MIN_STRAY_IMAGES)
             if p not in ours]
    if stray:
        raise InputError(f"{path}: {', '.join(stray)} matches no camera of {calib_path} "
                         f"(cameras: {', '.join(calib.names)}); calibrate it, or choose the "
                         "cameras with --cameras")
    if len(calib.cameras) < MIN_CAMERAS:
        raise InputError(f"{calib_path}: {len(calib.cameras)} camera(s) "
                         f"({', '.join(calib.names)}); {MIN_CAMERAS} are needed unless "
                         "--cameras names the ones to use")
    return calib


def open_movie(path: str | os.PathLike, calibration: str | os.PathLike | None = None,
               cameras=None, max_frame_mismatch: int = 0) -> Movie:
    """Open a movie directory: metadata, calibration, one reader per camera.

    Parameters
    ----------
    path : path-like
        The movie directory.
    calibration : path-like, optional
        A calibration file to use instead of the movie's (or its parent folder's).
    cameras : sequence of str, optional
        The calibrated cameras to use (two or more). By default every camera of the
        calibration, which must have three or more, and every camera file of the movie must
        belong to one of them.
    max_frame_mismatch : int
        Frames a camera may hold beyond those every camera holds, at either end; they are
        left out (``Movie.cropped``). By default the cameras must agree exactly.

    Raises
    ------
    InputError
        Not a folder, bad ``movie.toml``, no calibration, a camera without its file, a camera
        file without its camera, too few cameras, an unreadable file, cameras with different
        frame rates, frame numbers or frame counts (beyond ``max_frame_mismatch``), image
        sizes that contradict the calibration, an onset outside the frames. The message
        names the file and the problem.
    """
    path = Path(path)
    if not path.is_dir():
        raise InputError(f"{path}: not a movie directory")
    info = read_movie_toml(path / "movie.toml")
    calib, calib_path = _find_calibration(path, info, calibration)
    calib = _select_cameras(path, calib, calib_path, cameras)
    files = find_camera_files(path, calib.names)
    readers: dict[str, CameraReader] = {}
    try:
        for cam in calib.cameras:
            r = open_camera(files[cam.name])
            readers[cam.name] = r
            if cam.width is not None and cam.height is not None and \
                    (r.shape[1], r.shape[0]) != (cam.width, cam.height):
                raise InputError(f"{r.path}: frames are {r.shape[1]}×{r.shape[0]} (W×H) but "
                                 f"{calib_path} says {cam.width}×{cam.height} for {cam.name}")
        label = {n: files[n].name for n in readers}
        frames = common_frames({label[n]: (r.first_frame, len(r)) for n, r in readers.items()},
                               max_frame_mismatch, str(path))
        file_fps = camera_fps({label[n]: r.fps for n, r in readers.items()}, str(path))
        triggers = [r.trigger_frame for r in readers.values()]
        trigger = triggers[0] if None not in triggers and len(set(triggers)) == 1 else None
        onset, source = resolve_onset(info.onset_frame, trigger, frames,
                                      str(path / "movie.toml"))
    except BaseException:
        for r in readers.values():
            r.close()
        raise
    by_label = {label[n]: n for n in readers}
    fps = info.fps or file_fps or DEFAULT_FPS
    note = onset_note(onset, source, frames)
    if note is not None:
        log.warning("%s: %s", path / "movie.toml", note)
    return Movie(path=path, name=path.resolve().name, info=info, calibration=calib,
                 calibration_path=calib_path, readers=readers, fps=float(fps),
                 n_frames=frames.n_frames, first_frame=frames.first, onset_frame=onset,
                 onset_source=source, onset_note=note,
                 cropped={by_label[k]: v for k, v in frames.cropped.items()})
