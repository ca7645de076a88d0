"""``hullrec process`` on one movie: stream frames → 12-DOF kinematics → analysis → report.

Writes ``OUT/MOVIE/kinematics.csv`` (docs/conventions.md columns, ``frame`` being the camera's
own frame number, then extra columns: per-part quality, voxel counts, the frame status, the
self-check and each camera's view of the body), the
analysis (``wingbeats.csv``, ``summary.json``, with the perturbation onset from ``movie.toml``,
else the cameras' trigger, else the first frame), ``report.png``, and last
``OUT/MOVIE/reconstruction.json`` (absolute paths of the movie and calibration, settings,
segmentation levels, hinges, spans, filled and missing frames, timings, and the input hash;
written last, it is the completion marker). ``body_template.npz`` keeps the self-check's body
template (the movie's measured body, for ``hullrec export-mesh`` and ``hullrec overlay``).
A movie's outputs are replaced as a unit: they are written into a hidden sibling folder
``OUT/.MOVIE.partial`` and swapped in by renames once the whole movie succeeded (the old set
is kept as ``OUT/.MOVIE.old`` until the new one is in place, and put back if a run was killed
between the two renames), so OUT/MOVIE always holds either the old complete set or the new
one, never a mix, and a failure never replaces a good result with a partial one. A movie
whose kinematics cannot be analysed (too few wingbeats, say) keeps its kinematics; its
``summary.json`` gives the reason. With ``export_hull`` the voxel hulls are also saved
(``hull/``: one compressed ``.npz`` of voxel centres and part labels per frame) for viewing.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from calibration.io import atomic_write_text
from hullrec.angles import body_rotation, stroke_plane_rotation, wing_vectors
from hullrec.config import ReconstructionConfig
from hullrec.parts import FrameParts, WingPart
from hullrec.reconstruct import (
    VIEWS,
    FrameReconstructor,
    body_rotation_of,
    fit_reconstructor,
    predict_span,
    wing_constrained,
    wing_spans,
)
from hullrec.segment import BackgroundError
from hullrec.selfcheck import (
    SUSPECT_MOVIE_SHARE,
    SUSPECT_SCORE,
    FlyView,
    body_template,
    check_movie,
)
from hullrec.track import Kinematics, track

from .errors import InputError
from .fitted import STROKE_PLANE, TEMPLATE_FILE, BodyTemplate, write_body_template
from .moviedir import Movie, open_movie
from .tables import WINGBEATS_COLUMNS, kinematics_table

__all__ = ["MEASURED", "ProcessResult", "draw_report", "frames_record", "input_key",
           "outputs_complete", "process_movie", "read_again", "reconstruct_movie",
           "recover_outputs",
           "template_indices", "view_flags"]

#: The file written last into a movie's outputs: without it the folder is not complete.
MARKER = "reconstruction.json"

#: Frames spread through the movie whose body voxels make the self-check's body template.
TEMPLATE_FRAMES = 48

log = logging.getLogger(__name__)


def template_indices(n_frames: int) -> np.ndarray:
    """The frames whose body voxels make the self-check's body template: about
    :data:`TEMPLATE_FRAMES` spread evenly through a movie of ``n_frames`` frames.

    Returns
    -------
    numpy.ndarray of int, shape (k,), k ≤ min(n_frames, TEMPLATE_FRAMES)
        0-based frame indices of the movie, ascending, unique.
    """
    n = int(n_frames)
    return np.unique(np.linspace(0, n - 1, min(n, TEMPLATE_FRAMES)).round().astype(int))


@dataclass(frozen=True)
class ProcessResult:
    """What :func:`process_movie` did: output folder, frames, timings and quality counts."""

    out_dir: Path
    n_frames: int
    seconds: float
    frames_per_second: float
    missing: dict
    filled: dict


#: Memory (bytes) for the silhouettes kept from the per-frame pass for the self-check (a few
#: to some tens of kB per frame set); frames beyond it are read and segmented again.
VIEW_BUDGET_BYTES = 256 * 2**20


def reconstruct_movie(movie: Movie, config: ReconstructionConfig | None = None, *,
                      progress: bool = False, hull_dir: Path | None = None):
    """Run the per-frame chain over a whole movie, then the tracking; the frames whose wings
    were fitted in a wrong body frame (turned away, or reversed) are read again in a right
    one (:func:`read_again`) and the movie tracked again.

    Returns
    -------
    kinematics : hullrec.track.Kinematics
    status : numpy.ndarray of str, shape (n_frames,)
    reconstructor : hullrec.reconstruct.FrameReconstructor
    seconds : dict
        ``fit``, ``frames``, ``track``, ``read_again`` (with the second tracking) and
        ``self_check`` wall time, and
        ``read_again_frames``, the number of frames whose second reading was kept.
    template : numpy.ndarray, shape (m, 3)
        The self-check's body template (:func:`hullrec.selfcheck.body_template`; body
        coordinates, mm).

    The kinematics' ``views`` holds each camera's view of the body per frame
    (:data:`hullrec.reconstruct.VIEWS`; ``lost`` where the frame was not located).
    """
    cfg = config or ReconstructionConfig()
    t0 = time.perf_counter()
    n = movie.n_frames
    template_frames = set(template_indices(n).tolist())
    template_points = {}
    try:
        _, samples = movie.sample(cfg.background_frames)
        rec: FrameReconstructor = fit_reconstructor(movie.calibration, samples, cfg)
    except BackgroundError as exc:
        raise InputError(f"{movie.path}: {exc}") from None
    t1 = time.perf_counter()
    parts, status, views, wing_views = [], [], [], []
    n_cams = len(movie.calibration.cameras)
    frames = range(movie.n_frames)
    # (None: a bar only on a terminal, not in logs)
    bar = tqdm(frames, desc=movie.name, unit="frame", disable=None if progress else True,
               leave=False)
    prev = None
    spans: dict = {}  # side -> the last two frames' spans (body coordinates), or fewer
    kept, kept_bytes = {}, 0
    for i in bar:
        hint = {side: predict_span(s[0] if len(s) > 1 else None, s[-1])
                for side, s in spans.items()}
        r = rec(movie.read(i), prev_axis=prev, wing_hint=hint,
                keep_hull=hull_dir is not None or i in template_frames, keep_silhouettes=True)
        prev = r.parts.axis if r.status in MEASURED else None
        now = wing_spans(r.parts, rec.hinges) if r.status in MEASURED else {}
        spans = {side: [*spans.get(side, [])[-1:], s] for side, s in now.items()}
        parts.append(r.parts)
        status.append(r.status)
        views.append(r.views or ("lost",) * n_cams)
        wing_views.append(r.wing_views)
        if r.silhouettes is not None and kept_bytes < VIEW_BUDGET_BYTES:  # for the self-check
            kept[i] = [FlyView.of(s) for s in r.silhouettes]
            kept_bytes += sum(v.bits.nbytes + (0 if v.pin is None else v.pin.nbytes)
                              for v in kept[i])
        if r.hull is not None and i in template_frames and r.status == "ok":
            template_points[i] = r.hull.points[r.hull.body]
        if hull_dir is not None and r.hull is not None:
            _save_hull(hull_dir / f"{i:06d}.npz", r)
    bar.close()
    t2 = time.perf_counter()
    status, views = np.array(status), np.array(views, dtype=str).reshape(-1, n_cams)
    if not np.any(np.isin(status, MEASURED)):
        raise InputError(f"{movie.path}: no fly found in any frame "
                         f"({', '.join(sorted(set(status)))})")
    partial, unseen = view_flags(status, wing_views)
    kin = track(parts, movie.fps, cfg, hinges=rec.hinges, partial=partial, unseen=unseen)
    t_track = time.perf_counter()
    turned = kin.turned  # (set by track; read_again may be given kinematics without it)
    again = read_again(rec, movie, kin, parts, status, wing_views, hull_dir=hull_dir)
    if len(again):
        partial, unseen = view_flags(status, wing_views)
        kin = track(parts, movie.fps, cfg, hinges=rec.hinges, partial=partial, unseen=unseen)
    t_again = time.perf_counter()
    kin, template = self_check(kin, rec, movie, parts, template_points, progress=progress,
                               compare=~np.isin(views, ("cut", "out")), kept=kept)
    kin = replace(_flag_orientation(kin), views=views)
    if len(again):
        # a frame turned away: its body frame is the one interpolated from the frames around
        # it (a frame the checks found suspect stays suspect)
        q = kin.quality["body"].copy()
        took = again[turned[again] & np.isin(q[again], ("measured", "partial"))]
        q[took] = "filled"
        kin = replace(kin, quality={**kin.quality, "body": q},
                      filled={**kin.filled, "body": kin.filled["body"] + len(took)})
    t3 = time.perf_counter()
    return (kin, status, rec,
            {"fit": t1 - t0, "frames": t2 - t1, "track": t_track - t2,
             "read_again": t_again - t_track,
             "read_again_frames": len(again), "self_check": t3 - t_again}, template)


def read_again(rec: FrameReconstructor, movie: Movie, kin: Kinematics, parts: list,
               status, wing_views: list, *, hull_dir: Path | None = None) -> np.ndarray:
    """Read the frames whose wings were fitted in a wrong body frame again in a right one.

    A frame whose own dorsal side left the tracked one (``kin.turned``,
    :func:`hullrec.track.direction_outliers`) had its wings split by its own sagittal plane
    and fitted about the hinges its own body frame placed: it is reconstructed again in the
    tracked body frame (interpolated from the frames around it; :func:`reconstruct_movie`
    marks its body ``filled``). A frame read head to tail or dorsal to ventral where the
    movie decided the other way (``kin.flipped``) had its wings fitted about hinges on the
    wrong side of its centroid: it is reconstructed again in its own body frame, turned the
    movie's way (its body stays its own measurement). Either way the tracked wing spans are
    the fit's second start (a reconstructor without hinges fits no wings: its reversed
    frames are left as they are), and a frame whose second reading fails keeps its body but
    loses its wings. ``parts`` and ``wing_views`` are updated in place; returns the indices
    of the frames replaced.
    """
    none = np.zeros(len(parts), bool)
    turned = kin.turned if kin.turned is not None else none
    flipped = kin.flipped if kin.flipped is not None and \
        getattr(rec, "hinges", None) is not None else none
    todo = np.flatnonzero((turned | flipped) & np.isin(status, MEASURED)
                          & np.isfinite(kin.roll) & np.isfinite(kin.pitch))
    if not len(todo):
        return todo
    rot = body_rotation(kin.yaw, kin.pitch, kin.roll)
    for i in todo[~turned[todo]]:
        rot[i] = _own_frame(parts[i], rot[i])
    plane = stroke_plane_rotation(np.eye(3), STROKE_PLANE)
    done = []
    # read in ascending runs (a video decodes forward: a frame read alone seeks from the start)
    for chunk in np.array_split(todo, -(-len(todo) // READ_AGAIN_CHUNK)):
        for i, frames in zip(chunk, movie.sample_at(chunk.tolist()), strict=True):
            hint = {}
            for side in ("left", "right"):
                angles = [a[i] for a in kin.wings[side]]
                if np.isfinite(angles).all():
                    hint[side] = wing_vectors(*angles, plane, side)[0]
            r = rec(frames, frame=rot[i], wing_hint=hint, keep_hull=hull_dir is not None)
            if r.status in MEASURED:
                parts[i], wing_views[i] = r.parts, r.wing_views
                done.append(i)
                if hull_dir is not None and r.hull is not None:
                    _save_hull(hull_dir / f"{i:06d}.npz", r)
            else:  # its wings were fitted about the wrong hinges: not measured
                p = parts[i]
                parts[i] = replace(p, a=WingPart.missing(p.a.count),
                                   b=WingPart.missing(p.b.count))
    log.info("%s: %d of %d frames read again (%d turned away, in the tracked body frame; "
             "%d reversed, in their own turned round)", movie.name, len(done), len(todo),
             int(turned[todo].sum()), int((~turned[todo]).sum()))
    return np.array(done, int)


def _own_frame(parts: FrameParts, tracked: np.ndarray) -> np.ndarray:
    """A frame's own body frame (:func:`hullrec.reconstruct.body_rotation_of`) turned to the
    signs of ``tracked`` (3 × 3, columns ``x_b, y_b, z_b``); ``tracked`` itself where the
    frame has none."""
    r = body_rotation_of(parts)
    if not np.isfinite(r).all():
        return tracked
    sx = 1.0 if r[:, 0] @ tracked[:, 0] >= 0 else -1.0
    sz = 1.0 if r[:, 2] @ tracked[:, 2] >= 0 else -1.0
    return r * [sx, sx * sz, sz]


#: Frame statuses whose parts were measured.
MEASURED = ("ok", "partial")

#: Frames read at a time by :func:`read_again` (one ascending pass through a video each).
READ_AGAIN_CHUNK = 32


def view_flags(status: np.ndarray, wing_views) -> tuple[np.ndarray, np.ndarray]:
    """The ``partial`` and ``unseen`` flags of :func:`hullrec.track.track` from the frames.

    Parameters
    ----------
    status : numpy.ndarray of str, shape (n,)
        :class:`hullrec.reconstruct.FrameResult` statuses.
    wing_views : sequence of (tuple of str, tuple of str), length n
        Each camera's view of wing parts ``a``, ``b`` (``FrameResult.wing_views``; empty:
        not checked).

    Returns
    -------
    partial, unseen : numpy.ndarray of bool, shape (n, 3)
        For the body and parts ``a``, ``b``. Partial: the frame is ``partial``, or the wing
        is measured though some camera's image does not hold all of it. Unseen: the frame is
        ``edge`` (every part), or the wing is not :func:`hullrec.reconstruct.wing_constrained`.
    """
    status = np.asarray(status)
    n = len(status)
    partial = np.zeros((n, 3), bool)
    unseen = np.zeros((n, 3), bool)
    partial[:, :] = (status == "partial")[:, None]
    unseen[:, :] = (status == "edge")[:, None]
    for i, pair in enumerate(wing_views):
        for k, v in enumerate(pair):
            if not v:
                continue
            if wing_constrained(v):
                partial[i, 1 + k] |= any(x != "full" for x in v)
            else:
                unseen[i, 1 + k] = True
    return partial, unseen


def orientation_check(hinges: dict) -> dict:
    """Whether the movie's body frame agrees with anatomy: wing hinges lie on the thorax,
    anterior (``x_b`` > 0) and dorsal (``z_b`` > 0) of the body centroid. Both hinges found
    on the other side mean the cues disagreed: head and tail, or the dorsal side, may be
    reversed for the whole movie (which the self-check cannot see)."""
    h = np.array([np.asarray(hinges[s], float) for s in ("left", "right")])
    doubts = []
    if np.all(h[:, 0] < 0):
        doubts.append("the wing hinges lie posterior of the body centroid: head and tail may "
                      "be reversed")
    if np.all(h[:, 2] < 0):
        doubts.append("the wing hinges lie ventral of the body centroid: the fly may be read "
                      "upside down (roll and wing angles wrong)")
    return {"trusted": not doubts, "reason": "; ".join(doubts) or None,
            "hinges_anterior_mm": [round(float(v), 4) for v in h[:, 0]],
            "hinges_dorsal_mm": [round(float(v), 4) for v in h[:, 2]]}


def _flag_orientation(kin: Kinematics) -> Kinematics:
    """Every measured frame ``suspect`` when the movie's orientation is doubtful."""
    check = orientation_check(kin.hinges)
    if check["trusted"]:
        return kin
    log.warning("orientation doubtful: %s", check["reason"])
    return replace(kin, quality={k: np.where(np.isin(q, ("measured", "partial")), "suspect", q)
                                 for k, q in kin.quality.items()})


def self_check(kin: Kinematics, rec: FrameReconstructor, movie: Movie, parts,
               template_points: dict, *, progress: bool = False,
               compare: np.ndarray | None = None,
               kept: dict | None = None) -> tuple[Kinematics, np.ndarray]:
    """The fitted model projected back onto every frame's silhouettes
    (:mod:`hullrec.selfcheck`); frames that agree too little become ``suspect``.
    ``compare`` (n_frames, n_cams): the cameras compared in each frame (default all);
    ``kept``: silhouettes kept from the per-frame pass (others are read again). Returns the
    kinematics and the body template used (body coordinates, mm)."""
    idx = sorted(template_points)
    rot = body_rotation(kin.yaw[idx], kin.pitch[idx], kin.roll[idx]) if idx else np.empty(
        (0, 3, 3))
    template = body_template([template_points[i] for i in idx],
                             np.array([parts[i].centroid for i in idx]).reshape(-1, 3), rot,
                             rec.config.voxel_mm)

    def bar(frames):
        return tqdm(frames, desc=f"{movie.name} check", unit="frame",
                    disable=None if progress else True, leave=False)

    scores = check_movie(rec, movie.read, kin, template, views=compare, progress=bar,
                         kept=kept)
    with np.errstate(invalid="ignore"):
        worst = np.nanmin(np.where(np.isfinite(scores), scores, np.inf), axis=1)
    # (a frame with a part missing disagrees where that part is; it is flagged already)
    complete = np.all([~np.isin(q, ("missing", "unseen")) for q in kin.quality.values()],
                      axis=0)
    suspect = np.isfinite(worst) & (worst < SUSPECT_SCORE) & complete
    quality = {k: np.where(suspect & np.isin(q, ("measured", "partial")), "suspect", q)
               for k, q in kin.quality.items()}
    return replace(kin, agreement=scores, quality=quality), template


def _save_hull(path: Path, result) -> None:
    h = result.hull
    label = np.zeros(len(h), np.uint8)  # 0 wing or ghost, 1 body, 2 dark (pin)
    label[h.dark] = 2
    label[h.body] = 1
    np.savez_compressed(path, points=h.points.astype(np.float32), label=label,
                        voxel_mm=h.voxel_mm)


def _file_stamp(path: Path) -> list:
    """Name, size and modification time of a file, or of every file of a folder."""
    files = sorted(p for p in path.iterdir() if p.is_file()) if path.is_dir() else [path]
    return [[p.name, p.stat().st_size, p.stat().st_mtime_ns] for p in files]


def input_key(movie: Movie, config: ReconstructionConfig) -> str:
    """A hash of everything a movie's outputs depend on: camera files (name, size, time),
    the frames used, calibration, ``movie.toml``, settings and the hullrec version."""
    import hashlib
    from importlib.metadata import PackageNotFoundError, version

    try:
        ver = version("hullrec")
    except PackageNotFoundError:  # running from a source tree
        ver = "source"
    toml = movie.path / "movie.toml"
    doc = {
        "cameras": {n: _file_stamp(r.path) for n, r in movie.readers.items()},
        # the frames used: the cameras' common range (what --max-frame-mismatch crops)
        "frames": [movie.first_frame, movie.n_frames],
        "calibration": movie.calibration_path.read_text(encoding="utf-8", errors="replace"),
        "movie_toml": toml.read_text(encoding="utf-8") if toml.exists() else "",
        "settings": config.to_dict(),
        "version": ver,
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def _staging(out: Path) -> tuple[Path, Path]:
    """The hidden siblings of ``OUT/MOVIE``: the new set being written, the old set kept."""
    if out.name in ("", ".", ".."):  # never the output root itself
        raise ValueError(f"{out}: not a movie's output folder")
    return out.with_name(f".{out.name}.partial"), out.with_name(f".{out.name}.old")


def recover_outputs(out_dir: str | os.PathLike) -> None:
    """Put back the old complete outputs of a run killed between the two renames of the swap
    (``OUT/MOVIE`` gone, ``OUT/.MOVIE.old`` complete)."""
    out = Path(out_dir)
    _, old = _staging(out)
    if not out.exists() and old.is_dir() and outputs_complete(old):
        os.replace(old, out)


def _complete_marker(out_dir: str | os.PathLike) -> dict | None:
    """The parsed marker of a complete set of outputs in ``out_dir``, else None."""
    out = Path(out_dir)
    needed = ("kinematics.csv", "wingbeats.csv", "summary.json", MARKER)
    if not all((out / f).is_file() for f in needed):
        return None
    try:
        info = json.loads((out / MARKER).read_text())
    except (OSError, ValueError):
        return None
    return info if isinstance(info, dict) else None


def outputs_complete(out_dir: str | os.PathLike) -> bool:
    """Whether ``out_dir`` holds a complete set of ``hullrec process`` outputs (its marker,
    ``reconstruction.json``, readable, and the tables it completes)."""
    return _complete_marker(out_dir) is not None


def outputs_current(out_dir: Path, key: str) -> bool:
    """Whether ``out_dir`` holds complete outputs made from inputs with this key."""
    info = _complete_marker(out_dir)
    return info is not None and info.get("input_key") == key


def draw_report(out: Path, title: str | None = None) -> str | None:
    """``report.png`` of a movie's outputs in ``out``; a figure never costs the movie its
    results: on failure the error is logged and its type returned (None on success)."""
    from .report import write_movie_report

    try:
        write_movie_report(out, title=title)
    except Exception as exc:
        log.error("%s: report.png not written (%s: %s)",
                  out.with_name(title) if title else out, type(exc).__name__, exc)
        return type(exc).__name__
    return None


def _swap_in(stage: Path, out: Path) -> None:
    """Replace ``out`` by the complete folder ``stage``: two renames, the old set kept until
    the new one is in place (:func:`recover_outputs` puts it back after a kill between)."""
    _, old = _staging(out)
    shutil.rmtree(old, ignore_errors=True)
    if out.exists():
        os.replace(out, old)
    os.replace(stage, out)
    shutil.rmtree(old, ignore_errors=True)


def self_check_summary(table, names) -> dict:
    """The self-check in figures: medians, the worst 5 %, and the suspect frames."""
    if "fit_score" not in table:
        return {"threshold": SUSPECT_SCORE, "frames_checked": 0, "trusted": None,
                "reason": "no frame was checked"}
    fit = table["fit_score"].to_numpy(float)
    ok = np.isfinite(fit)

    def r(x):
        return round(float(x), 4) if np.isfinite(x) else None

    # flagged: below the threshold with no part missing (a missing part is flagged)
    suspect = int(np.sum(np.any([table[f"{p}_quality"] == "suspect"
                                 for p in ("body", "left", "right")], axis=0)))
    share = suspect / max(int(ok.sum()), 1)
    trusted = bool(share <= SUSPECT_MOVIE_SHARE) if ok.any() else None
    return {"threshold": SUSPECT_SCORE, "frames_checked": int(ok.sum()),
            "median": r(np.median(fit[ok])) if ok.any() else None,
            "p05": r(np.percentile(fit[ok], 5)) if ok.any() else None,
            "below_threshold": int(np.sum(fit[ok] < SUSPECT_SCORE)),
            "suspect_frames": suspect,
            "camera_median": {n: r(np.nanmedian(table[f"fit_{n}"].to_numpy(float)))
                              if np.isfinite(table[f"fit_{n}"].to_numpy(float)).any()
                              else None for n in names},
            "trusted": trusted,
            "reason": "no frame was checked" if trusted is None else None if trusted else (
                f"{suspect} of {int(ok.sum())} frames ({100 * share:.0f} %) fit the "
                f"silhouettes below {SUSPECT_SCORE}: more than "
                f"{100 * SUSPECT_MOVIE_SHARE:.0f} %, so the movie's wing model or hinges "
                "may be wrong throughout")}


def _table(kin: Kinematics, movie: Movie, status: np.ndarray):
    frame = movie.frame_numbers
    body = np.column_stack([kin.yaw, kin.pitch, kin.roll])
    fit = {}
    if kin.agreement is not None:
        a = kin.agreement
        with np.errstate(invalid="ignore"):
            fit["fit_score"] = np.where(np.isfinite(a).any(1), np.nanmin(
                np.where(np.isfinite(a), a, np.inf), axis=1), np.nan)
        fit.update({f"fit_{name}": a[:, c] for c, name in enumerate(movie.calibration.names)})
    extra = {
        "body_quality": kin.quality["body"],
        "left_quality": kin.quality["left"],
        "right_quality": kin.quality["right"],
        "body_voxels": kin.counts["body"],
        "left_voxels": kin.counts["left"],
        "right_voxels": kin.counts["right"],
        "status": status,
        **fit,
        **({} if kin.views is None else {f"view_{name}": kin.views[:, c] for c, name
                                         in enumerate(movie.calibration.names)}),
    }
    return kinematics_table(frame, movie.fps, movie.onset_frame, kin.position, body,
                            np.column_stack(kin.wings["left"]),
                            np.column_stack(kin.wings["right"]), extra)


def frames_record(movie: Movie) -> dict:
    """Where the movie's frames and onset came from, for ``summary.json`` and
    ``reconstruction.json``: ``onset_source``, ``onset_note`` (how ``movie.toml``'s
    ``onset_frame`` was read when the movie's first frame is not number 0, else None:
    :func:`pipeline.moviedir.onset_note`), ``first_frame``, ``last_frame`` (camera frame
    numbers) and ``frames_cropped`` (per camera whose extra frames were left out: ``start``,
    ``end``; empty when the cameras agreed)."""
    return {"onset_source": movie.onset_source, "onset_note": movie.onset_note,
            "first_frame": int(movie.first_frame),
            "last_frame": int(movie.first_frame + movie.n_frames - 1),
            "frames_cropped": {n: {"start": int(a), "end": int(b)}
                               for n, (a, b) in movie.cropped.items()}}


def _analyse(table, out: Path, fps: float, onset: int, pulse_ms: float, name: str,
             orientation: dict | None = None, frames: dict | None = None,
             self_check: dict | None = None) -> None:
    """Analysis and report of a movie's fresh kinematics (failures leave a reason)."""
    import pandas as pd

    from .analysis.summary import analyze_table, write_analysis

    kin_csv = str(out.with_name(name) / "kinematics.csv")  # its final place
    base = {"kinematics": kin_csv, "fps": fps, "onset_frame": onset, "pulse_ms": pulse_ms,
            **(frames or {})}
    if orientation is not None:
        base["orientation"] = orientation
    if self_check is not None:
        base["self_check"] = {k: self_check.get(k) for k in
                              ("trusted", "reason", "median", "suspect_frames",
                               "frames_checked")}
    try:
        wb, summary = analyze_table(table, fps, onset, name=kin_csv)
    except InputError as exc:
        log.warning("%s", exc)
        wb = pd.DataFrame(columns=list(WINGBEATS_COLUMNS))
        summary = {"latency_ms": None, "correction_time_ms": None,
                   "max_pitch_deflection_deg": None, "controller": None,
                   "controller_reason": f"not analysed: {exc}"}
    write_analysis(out, wb, {**base, **summary})
    draw_report(out, title=name)


def process_movie(path: str | os.PathLike, out_root: str | os.PathLike, *,
                  config: ReconstructionConfig | None = None,
                  calibration: str | os.PathLike | None = None, cameras=None,
                  progress: bool = False, export_hull: bool = False,
                  max_frame_mismatch: int = 0) -> ProcessResult:
    """Reconstruct one movie directory into ``OUT_ROOT/NAME/``.

    ``max_frame_mismatch``: frames a camera may hold beyond those all cameras hold, at either
    end (:func:`pipeline.moviedir.open_movie`); they are left out, with a warning, and
    recorded (``frames_cropped`` in ``summary.json`` and ``reconstruction.json``).

    Raises
    ------
    InputError
        Bad movie (missing or unreadable camera file, frame rates, numbers or counts that
        differ, no calibration, an onset outside the frames, no fly in view); nothing is
        written.
    """
    cfg = config or ReconstructionConfig()
    t0 = time.perf_counter()
    with open_movie(path, calibration, cameras, max_frame_mismatch) as movie:
        for cam, (a, b) in movie.cropped.items():
            log.warning("%s: camera %s holds %d frame(s) before and %d after the frames every "
                        "camera holds (%d..%d); they are left out", movie.path, cam, a, b,
                        movie.first_frame, movie.first_frame + movie.n_frames - 1)
        out = Path(out_root) / movie.name
        recover_outputs(out)
        stage, _ = _staging(out)
        shutil.rmtree(stage, ignore_errors=True)
        stage.mkdir(parents=True)
        hull_dir = stage / "hull" if export_hull else None
        if hull_dir is not None:
            hull_dir.mkdir()
        try:
            kin, status, rec, secs, template = reconstruct_movie(
                movie, cfg, progress=progress, hull_dir=hull_dir)
            read_again_frames = int(secs.pop("read_again_frames"))
            table = _table(kin, movie, status)
            views = kin.views
            n = movie.n_frames
            missing = {k: int(np.sum(np.isin(q, ("missing", "unseen"))))
                       for k, q in kin.quality.items()}
            info = {
                "movie": os.path.abspath(movie.path),
                "input_key": input_key(movie, cfg),
                "calibration": os.path.abspath(movie.calibration_path),
                "cameras": list(rec.names),
                "frames": n,
                "fps": movie.fps,
                "onset_frame": movie.onset_frame,
                **frames_record(movie),
                "camera_files": {nm: r.describe() for nm, r in movie.readers.items()},
                "status_counts": {s: int(np.sum(status == s)) for s in sorted(set(status))},
                "view_counts": {nm: {v: int(np.sum(views[:, c] == v)) for v in VIEWS
                                     if np.any(views[:, c] == v)}
                                for c, nm in enumerate(rec.names)},
                "filled_frames": kin.filled,
                "read_again_frames": read_again_frames,
                "missing_frames": missing,
                "unseen_frames": {k: int(np.sum(q == "unseen")) for k, q in kin.quality.items()},
                "partial_frames": {k: int(np.sum(q == "partial"))
                                   for k, q in kin.quality.items()},
                "self_check": self_check_summary(table, rec.names),
                "pin": rec.pin_check,
                "orientation": orientation_check(kin.hinges),
                "hinges_body_mm": {k: np.round(v, 4).tolist() for k, v in kin.hinges.items()},
                "wing_span_mm": {k: round(v, 4) for k, v in kin.span_mm.items()},
                "wing_planform": {**rec.wing_planform.to_dict(),
                                  "tip_extension": round(rec.wing_tip_extension, 4)},
                "segmentation": {nm: s.to_dict() for nm, s in zip(rec.names, rec.segmenters,
                                                                  strict=True)},
                "settings": cfg.to_dict(),
                "seconds": {k: round(v, 3) for k, v in secs.items()},
                "frame_sets_per_second": round(n / max(secs["frames"], 1e-9), 2),
            }
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise
    if info["self_check"]["trusted"] is False:
        log.warning("%s: self-check: %s", movie.name, info["self_check"]["reason"])
    try:
        atomic_write_text(stage / "kinematics.csv",
                          table.to_csv(index=False, float_format="%.6g"))
        write_body_template(stage / TEMPLATE_FILE, BodyTemplate(template, cfg.voxel_mm))
        _analyse(table, stage, movie.fps, movie.onset_frame, movie.info.pulse_ms,
                 movie.name, orientation=info["orientation"], frames=frames_record(movie),
                 self_check=info["self_check"])
        atomic_write_text(stage / MARKER, json.dumps(info, indent=2) + "\n")  # last
        _swap_in(stage, out)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    dt = time.perf_counter() - t0
    log.info("%s: %d frames in %.1f s; filled %s; missing %s", movie.name, n, dt, kin.filled,
             missing)
    return ProcessResult(out, n, dt, n / max(secs["frames"], 1e-9), missing, kin.filled)
