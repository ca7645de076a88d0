"""The movie a processed output was made from, opened again, and the movie's body template.

``hullrec overlay`` and ``hullrec export-mesh`` work from ``OUT/MOVIE``; what they need beyond
its tables comes from the original movie, the one ``reconstruction.json`` names:

- :func:`find_recorded`: a recorded path, absolute (``hullrec process`` records absolute paths)
  or, in outputs made before, relative to the folder ``hullrec process`` ran in: looked for
  from the current folder, then from each folder above ``OUT/MOVIE``;
- :func:`open_source`: the movie (``--movie`` and ``--calibration`` override the record),
  its cameras' extra frames cropped as ``hullrec process --max-frame-mismatch`` cropped them
  (``frames_cropped``), and its frames checked against the recorded ``first_frame`` and
  ``last_frame``;
- :func:`source_reconstructor`: its frame reconstructor, with the recorded segmentation
  levels over a background estimated again from the same sampled frames (as
  :func:`hullrec.reconstruct.fit_reconstructor` made it);
- :func:`measure_body_template`: the self-check's body template measured again from the
  body voxels of the same frames (:func:`pipeline.process.template_indices`), for outputs
  made before ``body_template.npz`` was saved;
- :func:`movie_body_template`: the saved template, else one measured again (a warning), else
  a one-line error; an empty template is an error too (``hullrec overlay`` and ``hullrec
  export-mesh`` alike).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np
import pandas as pd

from calibration import to_z_up
from hullrec.carve import projection_matrices
from hullrec.reconstruct import FrameReconstructor
from hullrec.segment import Segmenter, dark_background, estimate_background
from hullrec.selfcheck import body_template

from .errors import InputError
from .fitted import TEMPLATE_FILE, BodyTemplate, FittedMovie, frame_pose, read_body_template
from .moviedir import Movie, is_movie_dir, open_movie
from .process import template_indices

__all__ = ["check_rows", "find_recorded", "measure_body_template", "movie_body_template",
           "open_source", "reader_indices", "recorded_mismatch", "source_reconstructor"]

log = logging.getLogger(__name__)


def find_recorded(recorded: str | os.PathLike, out_dir: str | os.PathLike, *,
                  is_dir: bool) -> Path:
    """Where a path recorded in ``reconstruction.json`` is now.

    Parameters
    ----------
    recorded : path-like
        The recorded path. An absolute one is returned as it is; a relative one (outputs made
        before paths were recorded absolute) was relative to the folder ``hullrec process``
        ran in, so it is looked for from the current folder, then from ``out_dir`` and each
        folder above it.
    out_dir : path-like
        ``OUT/MOVIE``.
    is_dir : bool
        Whether a folder (a movie) or a file (a calibration) is looked for.

    Returns
    -------
    Path
        The first candidate that exists (for a folder: a movie directory,
        :func:`pipeline.moviedir.is_movie_dir`, and not ``out_dir`` itself, which bears the
        movie's name), else the recorded path itself (taken from the
        current folder) for the caller's error message.
    """
    p = Path(recorded)
    if p.is_absolute():
        return p
    out = Path(out_dir).absolute()
    for base in (Path.cwd(), out, *out.parents):
        candidate = base / p
        if is_dir:
            found = is_movie_dir(candidate) and candidate.resolve() != out.resolve()
        else:
            found = candidate.is_file()
        if found:
            if base != Path.cwd():
                log.info("%s: the recorded %s is relative; found it as %s", out, p, candidate)
            return candidate
    return p


def recorded_mismatch(info: dict, name: str = "reconstruction.json") -> int:
    """The ``--max-frame-mismatch`` that crops a movie as its outputs record.

    Parameters
    ----------
    info : dict
        ``reconstruction.json``: its ``frames_cropped`` (per camera, ``start`` and ``end``,
        the frames left out at either end; absent or empty when the cameras agreed).
    name : str
        Named in errors (the file).

    Returns
    -------
    int
        The most frames any camera had cropped at either end (0 when none was): the
        smallest tolerance with which :func:`pipeline.moviedir.common_frames` crops the
        same cameras' files to the same frames again.

    Raises
    ------
    InputError
        ``frames_cropped`` is not a mapping of cameras to whole, non-negative ``start`` and
        ``end``.
    """
    cropped = info.get("frames_cropped") or {}

    def count(n) -> bool:
        return isinstance(n, int) and not isinstance(n, bool) and n >= 0

    if not (isinstance(cropped, dict) and all(
            isinstance(c, dict) and count(c.get("start")) and count(c.get("end"))
            for c in cropped.values())):
        raise InputError(f"{name}: bad frames_cropped {cropped!r} (per camera, whole "
                         "numbers start and end ≥ 0)")
    return max((max(c["start"], c["end"]) for c in cropped.values()), default=0)


def _check_frames(fitted: FittedMovie, movie: Movie) -> None:
    """That the movie's frames are the recorded ``first_frame`` … ``last_frame`` (outputs
    that record them)."""
    rj = fitted.path / "reconstruction.json"
    first, last = fitted.info.get("first_frame"), fitted.info.get("last_frame")
    if first is None or last is None:
        return
    if not all(isinstance(v, int) and not isinstance(v, bool) for v in (first, last)):
        raise InputError(f"{rj}: first_frame and last_frame must be whole numbers, got "
                         f"{first!r} and {last!r}")
    got = (movie.first_frame, movie.first_frame + movie.n_frames - 1)
    if got != (first, last):
        raise InputError(f"{movie.path}: frames {got[0]}..{got[1]}, but {rj} records frames "
                         f"{first}..{last} (not the movie these outputs were made from?)")


def open_source(fitted: FittedMovie, movie=None, calibration=None) -> Movie:
    """The movie the outputs were made from.

    ``movie`` overrides ``reconstruction.json``'s ``movie``; the calibration is ``calibration``
    if given, else (when the movie is the recorded one) the recorded ``calibration`` if it is
    still there, else the movie's own. Cameras that held extra frames are cropped as
    ``hullrec process --max-frame-mismatch`` cropped them (:func:`recorded_mismatch`), so
    frame ``i`` of the movie is again row ``i`` of ``kinematics.csv``.

    Raises
    ------
    InputError
        No movie recorded or given, a movie that is not there, one :func:`open_movie`
        refuses, or one whose frames are not the recorded ``first_frame`` …
        ``last_frame``.
    """
    rj = fitted.path / "reconstruction.json"
    if movie is not None:
        src = Path(movie)
    elif fitted.info.get("movie"):
        src = find_recorded(fitted.info["movie"], fitted.path, is_dir=True)
    else:
        raise InputError(f"{rj}: names no movie (give --movie DIR)")
    if not src.is_dir():
        raise InputError(f"{src}: the movie of {fitted.path} is not there (moved or deleted?"
                         " give --movie DIR)")
    cal = Path(calibration) if calibration is not None else None
    if cal is None and movie is None and fitted.info.get("calibration"):
        recorded = find_recorded(fitted.info["calibration"], fitted.path, is_dir=False)
        cal = recorded if recorded.is_file() else None
    tolerance = recorded_mismatch(fitted.info, str(rj))
    opened = open_movie(src, cal, fitted.info.get("cameras"), max_frame_mismatch=tolerance)
    try:
        _check_frames(fitted, opened)
    except BaseException:
        opened.close()
        raise
    return opened


def _rebuild_segmenters(samples: list, levels: dict, names, percentile: float) -> tuple:
    """The movie's segmenters: a background estimated again from the sampled frames (as
    :func:`hullrec.reconstruct.fit_reconstructor` does), with the recorded levels."""
    segs = []
    for c, name in enumerate(names):
        frames = np.stack([fs[c] for fs in samples]).astype(np.float32)
        b = np.maximum(estimate_background(frames, percentile).astype(np.float32), 1e-6)
        unknown = dark_background(frames, b)
        lv = levels[name]
        segs.append(Segmenter(background=b, full_contrast=float(lv["full_contrast"]),
                              dark_contrast=float(lv["dark_contrast"]),
                              wing_contrast=float(lv["wing_contrast"]),
                              body_contrast=float(lv["body_contrast"]),
                              noise=float(lv["noise"]), open_px=int(lv["open_px"]),
                              unknown=unknown if unknown.any() else None))
    return tuple(segs)


def source_reconstructor(fitted: FittedMovie, src: Movie) -> FrameReconstructor:
    """The movie's frame reconstructor made again: its calibration levelled to the lab frame,
    the recorded segmentation levels over a background estimated again from the same sampled
    frames, the recorded pin decision and the measured wing planform.

    Raises
    ------
    InputError
        ``reconstruction.json`` has no segmentation levels for a camera.
    """
    names = src.calibration.names
    levels = fitted.info.get("segmentation") or {}
    lacking = [n for n in names if n not in levels]
    if lacking:
        raise InputError(f"{fitted.path / 'reconstruction.json'}: no segmentation levels for "
                         f"camera {', '.join(lacking)}")
    cfg = fitted.config
    level, r_up = to_z_up(src.calibration)
    _, samples = src.sample(cfg.background_frames)
    segs = _rebuild_segmenters(samples, levels, names, cfg.background_percentile)
    pin = fitted.info.get("pin") or {}
    return FrameReconstructor(projections=projection_matrices(level.dlt), R_up=r_up,
                              segmenters=segs, config=cfg, names=names,
                              use_pin=bool(pin.get("used", True)),
                              planform=fitted.model.planform,
                              tip_extension=fitted.model.tip_extension)


def measure_body_template(src: Movie, recon: FrameReconstructor,
                          table: pd.DataFrame) -> BodyTemplate:
    """The self-check's body template measured again from the movie.

    The body voxels of the frames ``hullrec process`` chose
    (:func:`pipeline.process.template_indices`; movie frame = table row), carried into body
    coordinates by the table's poses (:func:`hullrec.selfcheck.body_template`).

    Returns
    -------
    BodyTemplate
        Empty points when no sampled frame had a body and a pose.
    """
    want = template_indices(src.n_frames)
    points, centroids, rots = [], [], []
    for i, frames in zip(want, src.sample_at(want), strict=True):
        res = recon(frames, keep_hull=True)
        pose = frame_pose(table, int(i))
        if res.status != "ok" or res.hull is None or not pose.measured:
            continue
        points.append(res.hull.points[res.hull.body])
        centroids.append(res.parts.centroid)
        rots.append(pose.rotation)
    voxel = recon.config.voxel_mm
    pts = body_template(points, np.array(centroids).reshape(-1, 3),
                        np.array(rots).reshape(-1, 3, 3), voxel) if points else np.empty((0, 3))
    return BodyTemplate(points=pts, voxel_mm=voxel,
                        source=f"measured again from {src.path} ({len(points)} frames)")


def movie_body_template(fitted: FittedMovie, movie=None, calibration=None, *,
                        src: Movie | None = None,
                        recon: FrameReconstructor | None = None) -> BodyTemplate:
    """The movie's body template: ``OUT/MOVIE/body_template.npz`` if it is there, else
    measured again from the movie (with a warning; outputs made before the template was
    saved).

    Parameters
    ----------
    fitted : pipeline.fitted.FittedMovie
    movie, calibration : path-like, optional
        As for :func:`open_source` (used only without a saved template and without
        ``src``).
    src : pipeline.moviedir.Movie, optional
        The movie, already opened (:func:`open_source`), to measure the template from;
        default: opened here when needed.
    recon : hullrec.reconstruct.FrameReconstructor, optional
        Its reconstructor (:func:`source_reconstructor`), if already made.

    Raises
    ------
    InputError
        An unreadable saved template; no saved template and a movie that is gone or does not
        match the outputs; or an empty template (no frame's body measured).
    """
    saved = fitted.path / TEMPLATE_FILE
    if saved.exists():
        template = read_body_template(saved)
    elif src is not None:
        template = _measure_again(fitted, src, recon)
    else:
        try:
            src_cm = open_source(fitted, movie, calibration)
        except InputError as exc:
            raise InputError(f"{fitted.path}: no {TEMPLATE_FILE} to take the body from, and "
                             f"no movie to measure it again ({exc}; or --schematic-body for "
                             "an assumed body)") from None
        with src_cm as opened:
            template = _measure_again(fitted, opened, None)
    if not len(template.points):
        raise InputError(f"{template.source}: the body template is empty (no sampled frame's "
                         "body was measured)")
    return template


def _measure_again(fitted: FittedMovie, src: Movie,
                   recon: FrameReconstructor | None) -> BodyTemplate:
    log.warning("%s: no %s (outputs made before it was saved); measuring the body template "
                "again from %s (hullrec process --overwrite saves it)", fitted.path,
                TEMPLATE_FILE, src.path)
    check_rows(fitted, src)
    return measure_body_template(src, recon or source_reconstructor(fitted, src),
                                 fitted.table)


def reader_indices(frames: np.ndarray, first_frame: int, n_frames: int) -> np.ndarray:
    """Reader indices of the ``frame`` numbers of a movie's kinematics table.

    ``kinematics.csv`` has one row per frame of the movie, numbered either from 0 or from the
    movie's first frame number (``Movie.first_frame``: the cameras' own number of the
    movie's first frame, after any cropping; negative before a trigger for a ``.cine``); the
    index of frame ``f`` is ``f - first`` for the numbering its first row shows.

    Raises
    ------
    ValueError
        Numbering that is neither, or a table that does not cover the movie.
    """
    frames = np.asarray(frames, dtype=np.int64)
    if len(frames) != n_frames:
        raise ValueError(f"{len(frames)} rows for a movie of {n_frames} frames")
    start = int(frames[0])
    if start not in (first_frame, 0):
        raise ValueError(f"frames start at {start}, neither 0 nor the movie's first frame "
                         f"number ({first_frame})")
    idx = frames - start
    if not np.array_equal(idx, np.arange(n_frames)):
        raise ValueError("frames are not consecutive")
    return idx


def check_rows(fitted: FittedMovie, src: Movie) -> None:
    """That ``kinematics.csv`` has one row per frame of ``src`` (:func:`reader_indices`): the
    row of a frame is then its reader index.

    Raises
    ------
    InputError
        The table does not match the movie.
    """
    try:
        reader_indices(fitted.table["frame"].to_numpy(), src.first_frame, src.n_frames)
    except ValueError as exc:
        raise InputError(f"{fitted.path / 'kinematics.csv'} does not match {src.path}: "
                         f"{exc}") from None
