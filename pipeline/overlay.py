"""``hullrec overlay``: the fitted fly drawn over its own footage, for checking results by eye.

Two files in ``OUT/MOVIE`` (docs/conventions.md, "overlay.mp4 and overlay.png"):

- ``overlay.mp4`` (MPEG-4 Part 2, ``mp4v``; or ``overlay.avi``, Motion JPEG): the cameras side
  by side, each with the reconstructed body axis (tail to head), the head, the dorsal
  direction, the wing hinges and the outlines of the wing models projected onto the frame;
  above them the frame number, time, quality flags, status and self-check score;
- ``overlay.png``: a contact sheet of the frames that agree worst with their silhouettes
  (lowest ``fit_score``; without a self-check, the frames with the worst status and quality
  flags), each camera's window showing where the silhouette and the projected model agree
  and where either has pixels the other lacks.

The model is the self-check's (:mod:`hullrec.selfcheck`): the movie's own body template (the
body voxels of 48 frames spread through the movie, carried into body coordinates by the final
kinematics; ``body_template.npz`` as ``hullrec process`` saved it, or measured again for
outputs made before, :mod:`pipeline.source`) and each wing's measured model planform. The
silhouettes are made by the movie's recorded segmentation levels (``reconstruction.json``)
over a background estimated again from the same sampled frames, in the windows the
self-check compared (:func:`window_centre`), so the panels show what ``fit_score``
measured.

Computation (geometry, drawing, ranking) is in pure functions on arrays; only
:func:`write_overlay` and :func:`draw_overlay` touch files.
"""

from __future__ import annotations

import io
import logging
import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from hullrec.reconstruct import FrameReconstructor, locate_fly
from hullrec.selfcheck import _project, compared_masks, model_masks

from .errors import InputError
from .fitted import Pose, WingModel, frame_pose, posed_wings, read_fitted_movie
from .source import (
    check_rows,
    movie_body_template,
    open_source,
    reader_indices,
    source_reconstructor,
)

__all__ = ["OVERLAY_FORMATS", "OverlayResult", "ViewGeometry", "agreement_image",
           "compose_frame", "draw_overlay", "draw_view", "fly_geometry", "rank_frames",
           "reader_indices", "to_canvas", "window_centre", "write_overlay"]

log = logging.getLogger(__name__)

#: Video formats: suffix and OpenCV fourcc. ``mp4v`` (MPEG-4 Part 2 in .mp4) is written by
#: opencv-python-headless's own FFmpeg (H.264 is not) and opens in VLC, mpv and most desktop
#: players; Motion JPEG in .avi is the fallback.
OVERLAY_FORMATS = {"mp4": (".mp4", "mp4v"), "avi": (".avi", "MJPG")}

#: Colours (BGR, OpenCV): body axis, head, dorsal direction, hinges, left and right wing.
COLOURS = {"axis": (0, 230, 255), "head": (40, 40, 255), "dorsal": (60, 220, 60),
           "hinge": (255, 255, 255), "left": (255, 150, 30), "right": (30, 140, 255),
           "text": (255, 255, 255), "warn": (60, 180, 255), "bad": (60, 60, 255)}
#: Contact-sheet colours (RGB, 0-1): silhouette and model agree, silhouette only, model only.
AGREE_COLOURS = {"both": (0.2, 0.85, 0.2), "silhouette": (0.95, 0.15, 0.15),
                 "model": (0.15, 0.45, 1.0)}

#: Length of the dorsal tick from the body centroid along ``z_b`` (mm).
DORSAL_MM = 0.5
HEADER_PX = 40


@dataclass(frozen=True)
class ViewGeometry:
    """The fitted fly projected into one camera, OpenCV pixels of that camera's image.

    Attributes
    ----------
    centroid, head, tail, dorsal : numpy.ndarray, shape (2,)
        Body centroid; the ends of the body axis (the body's extent along ``x_b``); the point
        ``DORSAL_MM`` from the centroid along ``z_b``.
    hinges : dict of str to numpy.ndarray, shape (2,)
    wings : dict of str to numpy.ndarray, shape (k, 2)
        Outline of each measured wing model (point 0 the hinge).
    """

    centroid: np.ndarray
    head: np.ndarray
    tail: np.ndarray
    dorsal: np.ndarray
    hinges: dict
    wings: dict


@dataclass(frozen=True)
class OverlayResult:
    """What :func:`write_overlay` wrote: the two files, the video's frame count, the contact
    sheet's frames (worst first), how they were ranked (``fit_score`` or ``flags``) and each
    panel's Dice score of silhouette against model (per frame, per camera)."""

    video: Path
    sheet: Path
    frames: int
    sheet_frames: tuple
    ranking: str
    sheet_scores: tuple = ()


def fly_geometry(pose: Pose, model: WingModel, projections: np.ndarray,
                 body_x_mm: tuple[float, float]) -> list[ViewGeometry] | None:
    """Project the posed fly into every camera.

    Parameters
    ----------
    pose : pipeline.fitted.Pose
    model : pipeline.fitted.WingModel
    projections : numpy.ndarray, shape (n_cams, 3, 4)
        Camera matrices in the lab frame (OpenCV pixels).
    body_x_mm : (float, float)
        Tail and head ends of the body along ``x_b`` from the centroid (mm).

    Returns
    -------
    list of ViewGeometry, one per camera, or None when the body was not measured.
    """
    if not pose.measured:
        return None
    c, r = pose.position, pose.rotation
    pts = np.array([c, c + body_x_mm[1] * r[:, 0], c + body_x_mm[0] * r[:, 0],
                    c + DORSAL_MM * r[:, 2]])
    hinges = {s: c + r @ h for s, h in model.hinges.items()}
    wings = posed_wings(pose, model)
    out = []
    for p in projections:
        uv = _project(p, pts)
        out.append(ViewGeometry(centroid=uv[0], head=uv[1], tail=uv[2], dorsal=uv[3],
                                hinges={s: _project(p, h[None])[0] for s, h in hinges.items()},
                                wings={s: _project(p, w) for s, w in wings.items()}))
    return out


def to_canvas(uv: np.ndarray, scale: float) -> np.ndarray:
    """OpenCV pixel coordinates of an image enlarged ``scale`` times (as ``cv2.resize`` maps
    pixel centres: ``u' = (u + 0.5) · scale - 0.5``)."""
    return (np.asarray(uv, float) + 0.5) * scale - 0.5


def to_display(image: np.ndarray, bit_depth: int = 8) -> np.ndarray:
    """A camera frame as 8-bit grey, shape (H, W), full scale = ``2**bit_depth - 1``."""
    if image.dtype == np.uint8 and bit_depth == 8:
        return image
    top = float(2 ** bit_depth - 1)
    return np.clip(np.asarray(image, np.float32) * (255.0 / top) + 0.5, 0, 255).astype(np.uint8)


def _pts(uv: np.ndarray, scale: float) -> np.ndarray:
    """Fixed-point (4 fractional bits) canvas points for cv2 drawing with ``shift=4``."""
    return np.rint(to_canvas(uv, scale) * 16).astype(np.int32).reshape(-1, 2)


def draw_view(image: np.ndarray, geometry: ViewGeometry | None, *, scale: float = 1.0,
              title: str = "", bit_depth: int = 8) -> np.ndarray:
    """One camera's frame with the fitted fly drawn over it.

    Parameters
    ----------
    image : numpy.ndarray, shape (H, W)
        The camera frame (8 or 16 bit grey).
    geometry : ViewGeometry or None
        :func:`fly_geometry` for this camera (None: nothing to draw).
    scale : float
        Enlargement (nearest neighbour for whole numbers, bilinear otherwise).
    title : str
        Written at the top left.
    bit_depth : int
        Significant bits of ``image``.

    Returns
    -------
    numpy.ndarray, uint8, shape (round(H · scale), round(W · scale), 3)
        BGR.
    """
    grey = to_display(image, bit_depth)
    h, w = grey.shape
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    interp = cv2.INTER_NEAREST if float(scale).is_integer() else cv2.INTER_LINEAR
    canvas = cv2.cvtColor(cv2.resize(grey, size, interpolation=interp), cv2.COLOR_GRAY2BGR)
    aa, sh = cv2.LINE_AA, 4
    if geometry is not None:
        g = geometry
        for side, outline in g.wings.items():
            cv2.polylines(canvas, [_pts(outline, scale)], True, COLOURS[side], 1, aa, sh)
        tail, head = _pts(g.tail, scale)[0], _pts(g.head, scale)[0]
        cv2.line(canvas, tuple(tail), tuple(head), COLOURS["axis"], 1, aa, sh)
        cen, dor = _pts(g.centroid, scale)[0], _pts(g.dorsal, scale)[0]
        cv2.line(canvas, tuple(cen), tuple(dor), COLOURS["dorsal"], 1, aa, sh)
        for hinge in g.hinges.values():
            cv2.circle(canvas, tuple(_pts(hinge, scale)[0]), 3 * 16, COLOURS["hinge"], 1, aa, sh)
        cv2.circle(canvas, tuple(head), 3 * 16, COLOURS["head"], -1, aa, sh)
        arm = 3 * 16
        for d in ((arm, 0), (0, arm)):
            cv2.line(canvas, tuple(cen - d), tuple(cen + d), COLOURS["axis"], 1, aa, sh)
    if title:
        _text(canvas, title, (4, 14), COLOURS["text"])
    return canvas


def _text(canvas: np.ndarray, text: str, org: tuple[int, int], colour) -> None:
    """Text on a black box, readable on any background."""
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.42, 1)
    x, y = org
    cv2.rectangle(canvas, (x - 2, y - h - 3), (x + w + 2, y + base), (0, 0, 0), -1)
    cv2.putText(canvas, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.42, colour, 1, cv2.LINE_AA)


def compose_frame(views: list[np.ndarray], header: list[tuple[str, tuple]]) -> np.ndarray:
    """The views side by side under a header strip; even width and height (for the codecs).

    Parameters
    ----------
    views : list of numpy.ndarray, (H_k, W_k, 3) uint8
    header : list of (text, BGR colour)
        Pieces of the header, written one after the other on two lines (a piece starting
        with a newline starts the second).

    Returns
    -------
    numpy.ndarray, uint8, shape (H, W, 3)
    """
    height = max(v.shape[0] for v in views)
    gap = np.zeros((height, 2, 3), np.uint8)
    row = []
    for k, v in enumerate(views):
        if k:
            row.append(gap)
        pad = np.zeros((height - v.shape[0], v.shape[1], 3), np.uint8)
        row.append(np.concatenate([v, pad]))
    body = np.concatenate(row, axis=1)
    h, w = HEADER_PX + body.shape[0], body.shape[1]
    out = np.zeros((h + h % 2, w + w % 2, 3), np.uint8)
    out[HEADER_PX:HEADER_PX + body.shape[0], :w] = body
    x, y = 6, 16
    for text, colour in header:
        if text.startswith("\n"):
            x, y, text = 6, 34, text[1:]
        _text(out, text, (x, y), colour)
        (tw, _), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.42, 1)
        x += tw + 12
    return out


def _header(row: pd.Series, movie: str) -> list[tuple[str, tuple]]:
    """Frame number, time, quality flags, status and self-check of a kinematics row."""
    parts = [(movie, COLOURS["text"]), (f"frame {int(row['frame'])}", COLOURS["text"]),
             (f"t {float(row['t_ms']):.3f} ms", COLOURS["text"])]
    first = True
    for part in ("body", "left", "right"):
        col = f"{part}_quality"
        if col not in row:
            continue
        q = str(row[col])
        colour = COLOURS["text"] if q == "measured" else \
            COLOURS["warn"] if q in ("filled", "partial") else COLOURS["bad"]
        parts.append((("\n" if first else "") + f"{part} {q}", colour))
        first = False
    if "status" in row:
        s = str(row["status"])
        parts.append((("\n" if first else "") + f"status {s}",
                      COLOURS["text"] if s == "ok" else
                      COLOURS["warn"] if s == "partial" else COLOURS["bad"]))
        first = False
    if "fit_score" in row and np.isfinite(row["fit_score"]):
        parts.append((("\n" if first else "") + f"fit {float(row['fit_score']):.3f}",
                      COLOURS["text"]))
    return parts


def rank_frames(table: pd.DataFrame) -> tuple[np.ndarray, str]:
    """Rows of a kinematics table from the worst agreement with the silhouettes up.

    By ``fit_score`` (lowest first; rows without a score left out) when the table has one;
    otherwise by the frame's flags: a status other than ``ok`` first, then the most parts
    ``missing`` or ``unseen`` (3 points each), ``suspect`` (2) and ``filled`` or
    ``partial`` (1); ties in frame order.
    Rows whose body was not measured are left out (no model to show).

    Returns
    -------
    rows : numpy.ndarray of int
    ranking : str
        ``"fit_score"`` or ``"flags"``.
    """
    measured = np.isfinite(table[["x_mm", "y_mm", "z_mm"]].to_numpy(float)).all(axis=1)
    if "fit_score" in table:
        fit = table["fit_score"].to_numpy(float)
        ok = np.flatnonzero(measured & np.isfinite(fit))
        return ok[np.argsort(fit[ok], kind="stable")], "fit_score"
    points = {"missing": 3, "unseen": 3, "suspect": 2, "filled": 1, "partial": 1}
    bad = np.zeros(len(table))
    for part in ("body", "left", "right"):
        col = f"{part}_quality"
        if col in table:
            bad += table[col].map(points).fillna(0).to_numpy(float)
    if "status" in table:
        bad += 10.0 * (table["status"].astype(str) != "ok").to_numpy()
    rows = np.flatnonzero(measured)
    return rows[np.argsort(-bad[rows], kind="stable")], "flags"


def agreement_image(image: np.ndarray, silhouette: np.ndarray, model: np.ndarray,
                    roi: tuple[int, int, int, int], bit_depth: int = 8,
                    alpha: float = 0.55) -> np.ndarray:
    """A camera's window, coloured where silhouette and model agree or not.

    Parameters
    ----------
    image : numpy.ndarray, shape (H, W)
        The camera frame.
    silhouette, model : numpy.ndarray, uint8, shape (r1 - r0, c1 - c0)
        :func:`hullrec.selfcheck.compared_masks` of the window.
    roi : (r0, r1, c0, c1)
    alpha : float
        Opacity of the colours.

    Returns
    -------
    numpy.ndarray, float, shape (r1 - r0, c1 - c0, 3)
        RGB in 0..1: :data:`AGREE_COLOURS` ``both`` where both have the pixel,
        ``silhouette`` where only the image does, ``model`` where only the model does.
    """
    r0, r1, c0, c1 = roi
    grey = to_display(image, bit_depth)[r0:r1, c0:c1].astype(float) / 255.0
    rgb = np.repeat(grey[..., None], 3, axis=2)
    s, m = silhouette.astype(bool), model.astype(bool)
    for key, where in (("both", s & m), ("silhouette", s & ~m), ("model", m & ~s)):
        rgb[where] = (1 - alpha) * rgb[where] + alpha * np.asarray(AGREE_COLOURS[key])
    return rgb


def _tight(mask: np.ndarray, roi: tuple[int, int, int, int], margin: int = 6):
    """A square window around a mask's pixels (within the mask's own window ``roi``):
    the slice bounds in the mask, and the same window in image coordinates."""
    h, w = mask.shape
    rr, cc = np.nonzero(mask)
    if not len(rr):
        return (0, h, 0, w), roi
    half = (max(rr.max() - rr.min(), cc.max() - cc.min()) + 1) / 2 + margin
    mr, mc = (rr.max() + rr.min()) / 2, (cc.max() + cc.min()) / 2
    a0, a1 = max(0, int(mr - half)), min(h, int(np.ceil(mr + half)) + 1)
    b0, b1 = max(0, int(mc - half)), min(w, int(np.ceil(mc + half)) + 1)
    r0, c0 = roi[0], roi[2]
    return (a0, a1, b0, b1), (r0 + a0, r0 + a1, c0 + b0, c0 + b1)


def _dice(s: np.ndarray, m: np.ndarray) -> float:
    a, b = int(s.sum()), int(m.sum())
    return 2 * int(np.sum(s & m)) / (a + b) if a + b else float("nan")


def _body_extent(template: np.ndarray) -> tuple[float, float]:
    """Tail and head ends along ``x_b`` (mm) of a (non-empty) body template."""
    return float(template[:, 0].min()), float(template[:, 0].max())


def window_centre(recon: FrameReconstructor, images: list, status: str | None,
                  position: np.ndarray) -> np.ndarray:
    """Where the self-check centred a frame's segmented windows.

    ``hullrec process`` keeps the silhouettes of every frame its per-frame pass
    reconstructed (status ``ok`` or ``partial``), segmented in windows about the fly as
    located in that frame (:func:`hullrec.reconstruct.locate_fly`), and the self-check
    compares those; the other frames it segments about their fitted (smoothed or
    interpolated) position.

    Parameters
    ----------
    recon : hullrec.reconstruct.FrameReconstructor
    images : list of numpy.ndarray, shape (H, W)
        The frame of every camera, calibration order.
    status : str or None
        The frame's ``status`` in ``kinematics.csv`` (None: no such column).
    position : numpy.ndarray, shape (3,)
        The frame's fitted body centroid (mm, lab frame).

    Returns
    -------
    numpy.ndarray, shape (3,)
        The window centre (mm, lab frame).
    """
    if status in ("ok", "partial"):
        centre, _views = locate_fly(recon.projections, images, recon.segmenters)
        if centre is not None and np.isfinite(centre).all():
            return centre
    return np.asarray(position, float)


def _parse_range(frames, table: pd.DataFrame) -> np.ndarray:
    """Rows of the ``frames`` range ``(a, b)`` (kinematics ``frame`` numbers, ``b`` excluded,
    None = open)."""
    f = table["frame"].to_numpy()
    a, b = frames if frames is not None else (None, None)
    keep = np.ones(len(f), bool)
    if a is not None:
        keep &= f >= a
    if b is not None:
        keep &= f < b
    return np.flatnonzero(keep)


def _sheet_png(panels: list, ranking: str, movie: str, threshold: float | None) -> bytes:
    """The contact sheet as PNG bytes: one row of camera panels per frame, two frames a row."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    n_cams = max((len(p["views"]) for p in panels), default=1)
    groups = 2 if len(panels) > 4 else 1
    rows = max(1, -(-len(panels) // groups))
    fig, axes = plt.subplots(rows, groups * n_cams, figsize=(2.3 * groups * n_cams,
                                                             2.5 * rows + 0.9), squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    for k, p in enumerate(panels):
        r, g = divmod(k, groups)
        for c, (name, rgb, dice) in enumerate(p["views"]):
            ax = axes[r, g * n_cams + c]
            ax.imshow(rgb, interpolation="nearest")
            score = f"{dice:.2f}" if np.isfinite(dice) else "-"
            ax.set_title(f"{name}: {score}", fontsize=8)
            if c == 0:
                ax.text(0.0, 1.18, p["label"], transform=ax.transAxes, fontsize=8,
                        fontweight="bold", va="bottom")
    how = ("lowest fit_score first" if ranking == "fit_score" else
           "no fit_score in kinematics.csv: worst status and quality flags first")
    extra = f"; suspect below {threshold:g}" if threshold is not None else ""
    fig.suptitle(f"{movie}: frames that agree worst with their silhouettes ({how}{extra})",
                 fontsize=9)
    handles = [Patch(color=AGREE_COLOURS["both"], label="silhouette and model"),
               Patch(color=AGREE_COLOURS["silhouette"], label="silhouette only"),
               Patch(color=AGREE_COLOURS["model"], label="model only")]
    fig.legend(handles=handles, loc="lower center", ncol=3, fontsize=8, frameon=False)
    if not panels:
        fig.text(0.5, 0.5, "no measured frame to show", ha="center", va="center")
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def write_overlay(out_dir: str | os.PathLike, *, movie: str | os.PathLike | None = None,
                  calibration: str | os.PathLike | None = None,
                  frames: tuple[int | None, int | None] | None = None, every: int = 1,
                  scale: float = 1.0, fmt: str = "mp4", fps: float = 30.0, worst: int = 12,
                  progress: bool = False) -> OverlayResult:
    """Write ``overlay.mp4`` (or ``.avi``) and ``overlay.png`` into a processed movie's folder.

    Parameters
    ----------
    out_dir : path-like
        ``OUT/MOVIE`` of ``hullrec process``.
    movie, calibration : path-like, optional
        The movie directory and calibration file (default: those ``reconstruction.json``
        names).
    frames : (a, b), optional
        Only the kinematics frames ``a <= frame < b`` in the video (None: open end).
    every : int
        Every ``every``-th of those frames.
    scale : float
        Enlargement of the camera images.
    fmt : {"mp4", "avi"}
        :data:`OVERLAY_FORMATS`.
    fps : float
        Playback rate of the video (frames per second).
    worst : int
        Frames on the contact sheet.
    progress : bool
        A progress bar on a terminal.

    Raises
    ------
    InputError
        Outputs that cannot be read, a movie that is gone or does not match them, no frame
        in the range, or a video OpenCV cannot write.
    """
    from tqdm import tqdm

    from calibration.io import atomic_write_bytes

    if fmt not in OVERLAY_FORMATS:
        raise InputError(f"unknown overlay format {fmt!r} (known: {', '.join(OVERLAY_FORMATS)})")
    if every < 1 or scale <= 0 or fps <= 0 or worst < 0:
        raise InputError("every must be ≥ 1, scale and fps positive, worst ≥ 0")
    fitted = read_fitted_movie(out_dir)
    table = fitted.table
    out = fitted.path
    suffix, fourcc = OVERLAY_FORMATS[fmt]
    video_path, sheet_path = out / f"overlay{suffix}", out / "overlay.png"
    rows = _parse_range(frames, table)[::every]
    if not len(rows):
        raise InputError(f"{out / 'kinematics.csv'}: no frame in {frames[0]}:{frames[1]}")
    with open_source(fitted, movie, calibration) as src:
        check_rows(fitted, src)  # the row of a frame is its reader index
        names = src.calibration.names
        recon = source_reconstructor(fitted, src)
        proj = recon.projections
        depth = {n: r.bit_depth for n, r in src.readers.items()}
        body = movie_body_template(fitted, src=src, recon=recon)
        template = body.points
        extent = _body_extent(template)
        log.info("%s: body template of %d voxels (%s)", fitted.name, len(template),
                 body.source)

        # the video, frame by frame
        tmp = video_path.with_name(f".{video_path.stem}.partial{suffix}")
        writer = None
        try:
            bar = tqdm(rows, desc=f"{fitted.name} overlay", unit="frame",
                       disable=None if progress else True, leave=False)
            for row in bar:
                images = src.read(int(row))
                pose = frame_pose(table, row)
                geo = fly_geometry(pose, fitted.model, proj, extent)
                r = table.iloc[row]
                views = []
                for c, name in enumerate(names):
                    col = f"fit_{name}"
                    fit = f"  fit {float(r[col]):.2f}" if col in r and np.isfinite(r[col]) \
                        else ""
                    views.append(draw_view(images[c], None if geo is None else geo[c],
                                           scale=scale, title=f"{name}{fit}",
                                           bit_depth=depth[name]))
                frame = compose_frame(views, _header(r, fitted.name))
                if writer is None:
                    h, w = frame.shape[:2]
                    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*fourcc),
                                             float(fps), (w, h))
                    if not writer.isOpened():
                        raise InputError(f"{video_path}: OpenCV cannot write {fourcc} video "
                                         "here (try --format avi)")
                writer.write(frame)
            bar.close()
            writer.release()
            writer = None
            os.replace(tmp, video_path)
        finally:
            if writer is not None:
                writer.release()
            tmp.unlink(missing_ok=True)

        # the contact sheet
        order, ranking = rank_frames(table)
        if ranking != "fit_score":
            log.warning("%s: no fit_score in kinematics.csv (made before the self-check); the "
                        "contact sheet ranks frames by status and quality flags",
                        out / "kinematics.csv")
        chosen = [int(k) for k in order[:worst]]  # worst first
        ascending = sorted(chosen)  # (read in file order: videos decode forward)
        sets = dict(zip(ascending, src.sample_at(ascending), strict=True))
        spans = fitted.model.spans
        panels = []
        for row in chosen:
            images = sets[row]
            pose = frame_pose(table, row)
            status = str(table["status"].iloc[row]) if "status" in table else None
            sil = recon.silhouettes(images, window_centre(recon, images, status,
                                                          pose.position))
            masks = model_masks(proj, [s.roi for s in sil], position=pose.position,
                                rotation=pose.rotation, template=template,
                                voxel_mm=body.voxel_mm, wings=pose.wings,
                                hinges=fitted.model.hinges, spans=spans,
                                beta=fitted.model.beta,
                                planform=fitted.model.planform)
            views = []
            for c, name in enumerate(names):
                s, m = compared_masks(sil[c], masks[c])
                (a0, a1, b0, b1), roi = _tight(s | m, sil[c].roi)
                views.append((name, agreement_image(images[c], s[a0:a1, b0:b1],
                                                    m[a0:a1, b0:b1], roi, depth[name]),
                              _dice(s, m)))
            r = table.iloc[row]
            flags = [f"{p[0].upper()} {r[f'{p}_quality']}" for p in ("body", "left", "right")
                     if f"{p}_quality" in r and r[f"{p}_quality"] != "measured"]
            score = f"fit {float(r['fit_score']):.3f}" if "fit_score" in r and \
                np.isfinite(r["fit_score"]) else ""
            label = "  ".join(x for x in (f"frame {int(r['frame'])}", score, *flags) if x)
            panels.append({"label": label, "views": views})
    threshold = (fitted.info.get("self_check") or {}).get("threshold")
    atomic_write_bytes(sheet_path, _sheet_png(panels, ranking, fitted.name, threshold))
    return OverlayResult(video=video_path, sheet=sheet_path, frames=len(rows),
                         sheet_frames=tuple(int(table.iloc[k]["frame"]) for k in chosen),
                         ranking=ranking,
                         sheet_scores=tuple(tuple(v[2] for v in p["views"]) for p in panels))


def draw_overlay(out_dir: str | os.PathLike, **kwargs) -> str | None:
    """:func:`write_overlay` for ``hullrec process --overlay``: an overlay never costs the
    movie its results; on failure the error is logged and its type returned (None on
    success)."""
    try:
        write_overlay(out_dir, **kwargs)
    except Exception as exc:
        log.error("%s: overlay not written (%s: %s)", out_dir, type(exc).__name__, exc)
        return type(exc).__name__
    return None
