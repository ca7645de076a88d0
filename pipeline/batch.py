"""Many movies: find movie directories under the given paths and process each on its own.

A movie whose ``kinematics.csv`` already exists is skipped unless ``overwrite``; a failed
movie is reported and the others go on (its previous good results, if any, are untouched).
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path

from hullrec.config import ReconstructionConfig

from .errors import InputError
from .moviedir import is_movie_dir
from .process import process_movie

__all__ = ["MovieOutcome", "find_movies", "process_all"]

log = logging.getLogger(__name__)


def find_movies(paths) -> list[Path]:
    """Movie directories among ``paths`` and below them (sorted, without duplicates).

    Raises
    ------
    InputError
        A path that does not exist, or paths that hold no movie directory.
    """
    found: list[Path] = []
    for p in map(Path, paths):
        if not p.exists():
            raise InputError(f"{p}: no such file or directory")
        if is_movie_dir(p):
            found.append(p)
            continue
        if not p.is_dir():
            raise InputError(f"{p}: not a movie directory")
        for root, dirs, _ in os.walk(p):
            dirs[:] = sorted(d for d in dirs if not d.startswith("."))
            r = Path(root)
            if r != p and is_movie_dir(r):
                found.append(r)
                dirs[:] = []  # a movie's sub-folders are its cameras
    unique = sorted({f.resolve(): f for f in found}.values())
    if not unique:
        raise InputError(f"{', '.join(map(str, paths))}: no movie directories found")
    names = [u.name for u in unique]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"several movies are named {', '.join(dup)}: outputs would collide "
                         "(OUT/NAME/); process them separately")
    return unique


@dataclass(frozen=True)
class MovieOutcome:
    """One movie's result in a batch: ``status`` is ``done``, ``skipped`` or ``failed``."""

    movie: Path
    status: str
    message: str
    seconds: float


def process_all(paths, out_root, *, config: ReconstructionConfig | None = None,
                calibration=None, overwrite: bool = False, progress: bool = False,
                export_hull: bool = False) -> list[MovieOutcome]:
    """Process every movie under ``paths`` into ``out_root``; never stops at a failure."""
    out_root = Path(out_root)
    outcomes = []
    for movie in find_movies(paths):
        t0 = time.perf_counter()
        done = out_root / movie.name / "kinematics.csv"
        if done.exists() and not overwrite:
            outcomes.append(MovieOutcome(movie, "skipped", "outputs exist (use --overwrite)",
                                         0.0))
            continue
        try:
            res = process_movie(movie, out_root, config=config, calibration=calibration,
                                progress=progress, export_hull=export_hull)
        except (InputError, OSError) as exc:
            log.error("%s", exc)
            outcomes.append(MovieOutcome(movie, "failed", str(exc).splitlines()[0],
                                         time.perf_counter() - t0))
            continue
        missing = max(res.missing.get("left", 0), res.missing.get("right", 0))
        msg = (f"{res.n_frames} frames, {res.frames_per_second:.0f} frame sets/s; filled "
               f"{sum(res.filled.values())}, wing missing {missing}")
        outcomes.append(MovieOutcome(movie, "done", msg, res.seconds))
    return outcomes
