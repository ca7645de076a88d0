"""The movie a processed output was made from, opened again, and the movie's body template.

``hullrec overlay`` and ``hullrec export-mesh`` work from ``OUT/MOVIE``; what they need beyond
its tables comes from the original movie, the one ``reconstruction.json`` names:

- :func:`find_recorded`: a recorded path, absolute (``hullrec process`` records absolute paths)
  or, in outputs made before, relative to the folder ``hullrec process`` ran in: looked for
  from the current folder, then from each folder above ``OUT/MOVIE``;
- :func:`open_source`: the movie (``--movie`` and ``--calibration`` override the record);
- :func:`source_reconstructor`: its frame reconstructor, with the recorded segmentation
  levels over a background estimated again from the same sampled frames (as
  :func:`hullrec.reconstruct.fit_reconstructor` made it);
- :func:`measure_body_template`: the self-check's body template measured again from the
  body voxels of the same :data:`TEMPLATE_FRAMES` frames, for outputs made before
  ``body_template.npz`` was saved;
- :func:`movie_body_template`: the saved template, else one measured again (logged), else a
  one-line error.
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
from .process import TEMPLATE_FRAMES

__all__ = ["TEMPLATE_FRAMES", "check_rows", "find_recorded", "measure_body_template",
           "movie_body_template", "open_source", "reader_indices", "source_reconstructor"]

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


def open_source(fitted: FittedMovie, movie=None, calibration=None) -> Movie:
    """The movie the outputs were made from.

    ``movie`` overrides ``reconstruction.json``'s ``movie``; the calibration is ``calibration``
    if given, else (when the movie is the recorded one) the recorded ``calibration`` if it is
    still there, else the movie's own.

    Raises
    ------
    InputError
        No movie recorded or given, a movie that is not there, or one :func:`open_movie`
        refuses.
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
    return open_movie(src, cal, fitted.info.get("cameras"))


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
                              planform=(fitted.model.chord_ratio,
                                        fitted.model.leading_edge_fraction))


def measure_body_template(src: Movie, recon: FrameReconstructor,
                          table: pd.DataFrame) -> BodyTemplate:
    """The self-check's body template measured again from the movie.

    The body voxels of :data:`TEMPLATE_FRAMES` frames spread through the movie (as
    ``hullrec process`` chose them; reader index = table row), carried into body
    coordinates by the table's poses (:func:`hullrec.selfcheck.body_template`).

    Returns
    -------
    BodyTemplate
        Empty points when no sampled frame had a body and a pose.
    """
    n = src.n_frames
    want = np.unique(np.linspace(0, n - 1, min(n, TEMPLATE_FRAMES)).round().astype(int))
    per_cam = [r.sample(want) for r in src.readers.values()]
    points, centroids, rots = [], [], []
    for k, i in enumerate(want):
        res = recon([fs[k] for fs in per_cam], keep_hull=True)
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


def movie_body_template(fitted: FittedMovie, movie=None, calibration=None) -> BodyTemplate:
    """The movie's body template: ``OUT/MOVIE/body_template.npz`` if it is there, else
    measured again from the movie (with a log message; outputs made before the template was
    saved).

    Parameters
    ----------
    fitted : pipeline.fitted.FittedMovie
    movie, calibration : path-like, optional
        As for :func:`open_source` (used only without a saved template).

    Raises
    ------
    InputError
        An unreadable saved template; no saved template and a movie that is gone or does not
        match the outputs; or an empty template (no frame's body measured).
    """
    saved = fitted.path / TEMPLATE_FILE
    if saved.exists():
        template = read_body_template(saved)
    else:
        try:
            src_cm = open_source(fitted, movie, calibration)
        except InputError as exc:
            raise InputError(f"{fitted.path}: no {TEMPLATE_FILE} to take the body from, and "
                             f"no movie to measure it again ({exc}; or --schematic-body for "
                             "an assumed body)") from None
        log.warning("%s: no %s (outputs made before it was saved); measuring the body template "
                    "again from %s (hullrec process --overwrite saves it)", fitted.path,
                    TEMPLATE_FILE, src_cm.path)
        with src_cm as src:
            check_rows(fitted, src)
            template = measure_body_template(src, source_reconstructor(fitted, src),
                                             fitted.table)
    if not len(template.points):
        raise InputError(f"{template.source}: the body template is empty (no sampled frame's "
                         "body was measured)")
    return template


def reader_indices(frames: np.ndarray, first_frame: int, n_frames: int) -> np.ndarray:
    """Reader indices of the ``frame`` numbers of a movie's kinematics table.

    ``kinematics.csv`` has one row per frame of the movie, numbered either from 0 or from the
    camera's own first frame number (``CameraReader.first_frame``; negative before a trigger
    for a ``.cine``); the index of frame ``f`` is ``f - first`` for the numbering its first
    row shows.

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
        raise ValueError(f"frames start at {start}, neither 0 nor the camera's first frame "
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
    first = next(iter(src.readers.values())).first_frame
    try:
        reader_indices(fitted.table["frame"].to_numpy(), first, src.n_frames)
    except ValueError as exc:
        raise InputError(f"{fitted.path / 'kinematics.csv'} does not match {src.path}: "
                         f"{exc}") from None
