"""Many movies: find movie directories under the given paths and process each on its own.

A movie whose outputs are complete and current (same inputs and settings) is skipped unless
``overwrite``; a failed movie is reported and the others go on (its previous good results,
if any, are untouched).
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path

from hullrec.config import ReconstructionConfig

from .errors import InputError
from .moviedir import is_movie_dir, open_movie
from .process import (
    draw_report,
    input_key,
    outputs_current,
    process_movie,
    recover_outputs,
)

__all__ = ["MovieOutcome", "find_movies", "process_all", "process_one"]

log = logging.getLogger(__name__)

#: How long ``--scheduler`` waits for the Dask scheduler to answer.
CONNECT_TIMEOUT = "20s"
#: Where the traceback of a movie's unexpected error is written: ``OUT/.logs/NAME.traceback.txt``
#: (hidden, so that no movie's outputs can collide with it).
LOG_DIR = ".logs"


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
    # a movie named by '.' or '..' is named by its folder ('.' has no name of its own)
    unique = sorted({f.resolve(): f.resolve() if f.name in ("", ".", "..") else f
                     for f in found}.values())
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


#: The BLAS libraries' thread counts. They are read once, when numpy loads: a spawned worker
#: has loaded numpy (unpickling its first task imports this module) before any initializer
#: runs, so they must be in the environment it starts with (:func:`_one_blas_thread`).
BLAS_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _limit_threads() -> None:
    """One OpenCV thread per worker process (workers already share the cores)."""
    import cv2

    cv2.setNumThreads(1)


@contextlib.contextmanager
def _one_blas_thread():
    """``os.environ`` with one BLAS thread for the worker processes started meanwhile
    (numpy's linear algebra here is small: more threads only spin beside the other workers);
    the variables as they were afterwards."""
    old = {v: os.environ.get(v) for v in BLAS_THREAD_VARS}
    os.environ.update(dict.fromkeys(BLAS_THREAD_VARS, "1"))
    try:
        yield
    finally:
        for var, value in old.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


def _first_line(exc: BaseException) -> str:
    return (str(exc).splitlines() or [""])[0]


def _unexpected(exc: BaseException, trace: Path) -> str:
    """One line for an unexpected error; its traceback goes to ``trace`` (if writable)."""
    import traceback

    first = _first_line(exc)
    msg = f"unexpected error ({type(exc).__name__}: {first})" if first else \
        f"unexpected error ({type(exc).__name__})"
    try:
        trace.parent.mkdir(parents=True, exist_ok=True)
        trace.write_text("".join(traceback.format_exception(exc)), encoding="utf-8")
    except OSError:
        return msg
    return f"{msg}; traceback in {trace}"


def process_one(movie: Path, out_root: Path, *, config: ReconstructionConfig | None = None,
                calibration=None, cameras=None, overwrite: bool = False,
                progress: bool = False, export_hull: bool = False,
                max_frame_mismatch: int = 0, overlay: bool = False) -> MovieOutcome:
    """Process one movie unless its outputs are complete and current; never raises for bad
    input (the outcome says what went wrong). With ``overlay``, ``overlay.mp4`` and
    ``overlay.png`` are drawn too (:mod:`pipeline.overlay`), for a skipped movie only when
    missing; an overlay that fails is reported in the message and fails no movie."""
    cfg = config or ReconstructionConfig()
    t0 = time.perf_counter()
    trace = out_root / LOG_DIR / f"{movie.name}.traceback.txt"
    try:
        recover_outputs(out_root / movie.name)
        if not overwrite:
            with open_movie(movie, calibration, cameras, max_frame_mismatch) as m:
                key = input_key(m, cfg)
            if outputs_current(out_root / movie.name, key):
                msg = "outputs are complete and current"
                if not (out_root / movie.name / "report.png").is_file():
                    failed = draw_report(out_root / movie.name)
                    msg += f"; report.png not written ({failed})" if failed else \
                        "; report.png redrawn"
                if overlay and not (out_root / movie.name / "overlay.png").is_file():
                    msg += _overlay(out_root / movie.name, movie, calibration)
                return MovieOutcome(movie, "skipped", msg, 0.0)
        res = process_movie(movie, out_root, config=cfg, calibration=calibration,
                            cameras=cameras, progress=progress, export_hull=export_hull,
                            max_frame_mismatch=max_frame_mismatch)
    except (InputError, OSError) as exc:
        log.error("%s", exc)
        return MovieOutcome(movie, "failed", _first_line(exc) or type(exc).__name__,
                            time.perf_counter() - t0)
    except Exception as exc:  # a bug or an input we did not foresee: this movie fails alone
        msg = _unexpected(exc, trace)
        log.error("%s: %s", movie, msg)
        return MovieOutcome(movie, "failed", msg, time.perf_counter() - t0)
    try:
        trace.unlink(missing_ok=True)
    except OSError:
        pass
    missing = max(res.missing.get("left", 0), res.missing.get("right", 0))
    msg = (f"{res.n_frames} frames, {res.frames_per_second:.0f} frame sets/s; filled "
           f"{sum(res.filled.values())}, wing missing {missing}")
    seconds = res.seconds
    if overlay:
        t1 = time.perf_counter()
        msg += _overlay(res.out_dir, movie, calibration)
        seconds += time.perf_counter() - t1
    return MovieOutcome(movie, "done", msg, seconds)


def _overlay(out_dir: Path, movie: Path, calibration) -> str:
    """Draw a movie's overlay; the message's end (a failure is logged, never raised)."""
    from .overlay import draw_overlay

    failed = draw_overlay(out_dir, movie=movie, calibration=calibration)
    return f"; overlay not written ({failed})" if failed else "; overlay written"


def process_all(paths, out_root, *, config: ReconstructionConfig | None = None,
                calibration=None, cameras=None, overwrite: bool = False,
                progress: bool = False, export_hull: bool = False, workers: int = 1,
                scheduler: str | None = None, max_frame_mismatch: int = 0,
                overlay: bool = False) -> list[MovieOutcome]:
    """Process every movie under ``paths`` into ``out_root``; never stops at a failure.

    Movies whose outputs are complete and made from the same inputs and settings (a hash in
    ``reconstruction.json``) are skipped, so an interrupted batch resumes where it stopped.
    With ``workers`` > 1 the movies run in a process pool (one thread each); with
    ``scheduler`` (a Dask distributed scheduler's address, e.g. ``tcp://host:8786``) on that
    cluster's workers, which must see the movies and ``out_root`` at the same paths. The outcomes
    are also written to ``OUT/batch_summary.csv``, and the results of every analysed movie
    under ``out_root`` to ``OUT/experiment_summary.csv`` and ``.png``. ``max_frame_mismatch``:
    frames a camera may hold beyond those all its movie's cameras hold, cropped
    (:func:`pipeline.moviedir.open_movie`). With ``overlay``, each movie's ``overlay.mp4``
    and ``overlay.png`` are drawn (:func:`process_one`).
    """
    out_root = Path(out_root)
    movies = find_movies(paths)
    _check_output(out_root)
    kw = dict(config=config, calibration=calibration, cameras=cameras, overwrite=overwrite,
              export_hull=export_hull, max_frame_mismatch=max_frame_mismatch,
              overlay=overlay)
    if scheduler is not None:
        outcomes = _on_cluster(scheduler, movies, out_root, progress, kw)
    elif workers <= 1 or len(movies) == 1:
        outcomes = [process_one(m, out_root, progress=progress, **kw) for m in movies]
    else:
        outcomes, broken = _in_pool(movies, workers, out_root, progress, kw)
        # A worker that dies (killed, out of memory) breaks the whole pool: every movie not
        # finished then failed with it. Each of those runs again on its own, so that only
        # the movie that kills its worker fails.
        for i in broken:
            again, still = _in_pool([movies[i]], 1, out_root, False, kw)
            outcomes[i] = again[0] if not still else MovieOutcome(
                movies[i], "failed", "its worker process died (killed, or out of memory)",
                0.0)
            if still:
                log.error("%s: %s", movies[i], outcomes[i].message)
    _write_summary(out_root, outcomes)
    _experiment_report(out_root)
    return outcomes


def _check_output(out_root: Path) -> None:
    """Fail before any work when the output folder cannot be made or written."""
    import tempfile

    try:
        out_root.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out_root):
            pass
    except OSError as exc:
        raise InputError(f"{out_root}: cannot write the outputs here "
                         f"({exc.strerror or type(exc).__name__})") from None


def _in_pool(movies: list[Path], workers: int, out_root: Path, progress: bool, kw: dict):
    """Movies in a process pool: their outcomes, and the indices of those that a dying
    worker took down with the pool (``BrokenProcessPool``)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # spawn, not fork: forking a process whose OpenCV/BLAS threads hold locks can hang
    ctx = multiprocessing.get_context("spawn")
    with _one_blas_thread():  # workers start on demand, so for the pool's whole life
        return _run_pool(ProcessPoolExecutor(max_workers=workers, initializer=_limit_threads,
                                             mp_context=ctx), movies, out_root, progress, kw)


def _run_pool(pool, movies: list[Path], out_root: Path, progress: bool, kw: dict):
    """:func:`_in_pool` on a started ``pool`` (shut down before it returns)."""
    from concurrent.futures.process import BrokenProcessPool

    from tqdm import tqdm

    outcomes, broken = [], []
    try:
        futures = [pool.submit(process_one, m, out_root, **kw) for m in movies]
        for i, (f, m) in enumerate(tqdm(list(zip(futures, movies, strict=True)),
                                        desc="movies", unit="movie",
                                        disable=None if progress else True)):
            try:
                outcomes.append(f.result())
            except BrokenProcessPool:
                broken.append(i)
                outcomes.append(MovieOutcome(m, "failed", "its worker process died", 0.0))
            except Exception:
                outcomes.append(_result(f, m, out_root))
    except BaseException:  # Ctrl-C (which reaches the workers too): start no other movie
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    return outcomes, broken


def _result(future, movie: Path, out_root: Path) -> MovieOutcome:
    """A worker's outcome, or a failed one when the worker could not give it."""
    try:
        return future.result()
    except Exception as exc:
        msg = _unexpected(exc, out_root / LOG_DIR / f"{movie.name}.traceback.txt")
        log.error("%s: %s", movie, msg)
        return MovieOutcome(movie, "failed", msg, 0.0)


def _cluster_worker(movie: Path, out_root: Path, kw: dict) -> MovieOutcome:
    _limit_threads()
    return process_one(movie, out_root, **kw)


def _on_cluster(address: str, movies: list[Path], out_root: Path, progress: bool,
                kw: dict) -> list[MovieOutcome]:
    """Each movie as one task on the Dask cluster at ``address``; outcomes in movie order."""
    try:
        from distributed import Client
    except ImportError:
        raise InputError("--scheduler needs Dask: pip install 'hullrec[cluster]'") from None
    from tqdm import tqdm

    try:
        client = Client(address, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"{address}: cannot reach the Dask scheduler ({exc})") from None
    with client:
        futures = client.map(_cluster_worker, movies, out_root=out_root.resolve(), kw=kw,
                             pure=False)
        return [_result(f, m, out_root) for f, m in
                tqdm(list(zip(futures, movies, strict=True)), desc="movies", unit="movie",
                     disable=None if progress else True)]


def _experiment_report(out_root: Path) -> None:
    from .report import write_experiment_report

    try:
        write_experiment_report(out_root)
    except Exception as exc:  # the figures must never cost the batch its results
        log.error("%s: experiment summary not written (%s: %s)", out_root,
                  type(exc).__name__, exc)


def _write_summary(out_root: Path, outcomes: list[MovieOutcome]) -> None:
    import pandas as pd

    from calibration.io import atomic_write_text

    table = pd.DataFrame({"movie": [o.movie.name for o in outcomes],
                          "path": [str(o.movie) for o in outcomes],
                          "status": [o.status for o in outcomes],
                          "message": [o.message for o in outcomes],
                          "seconds": [round(o.seconds, 2) for o in outcomes]})
    atomic_write_text(out_root / "batch_summary.csv", table.to_csv(index=False))
