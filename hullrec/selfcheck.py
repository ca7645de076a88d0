"""A self-check that needs no ground truth: the fitted fly projected back onto its silhouettes.

On real footage there is no truth to compare with, but the images are there. For every frame
the final kinematics (smoothed and interpolated, as written to ``kinematics.csv``) pose a model
of the fly, which is projected into every camera and compared with that camera's silhouette:

- **body**: a template of the movie's own body, measured rather than assumed: the body voxels
  of sampled frames carried into body coordinates by the final kinematics and kept where at
  least half of the samples agree (:func:`body_template`);
- **wings**: the reconstruction's wing model (a flat planform of the movie's measured chord
  ratio × span, taper and share of the chord ahead of the span axis,
  :attr:`hullrec.reconstruct.FrameReconstructor.wing_planform`) from each hinge along the
  fitted span and chord, at the movie's median span.

The score of a camera is the Dice coefficient (F1) ``2 |S ∩ M| / (|S| + |M|)`` between the
fly's silhouette ``S`` (legs and the pin left out, since the model has neither) and the
projected model ``M``, over the segmented window. A frame's score is its worst camera's. Frames
below :data:`SUSPECT_SCORE` are flagged ``suspect`` by the pipeline. A wrong body frame, a
wing on the wrong side or turned the wrong way about its span, a wing fitted to clutter: each
moves the model off its silhouette in at least one view. A movie-wide error that the model
shares with itself (head and tail swapped in every frame) is invisible to this check; the
orientation has its own cues (:mod:`hullrec.track`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from .angles import body_rotation, stroke_plane_rotation, wing_vectors
from .carve import pixels_per_mm
from .wingfit import Planform, outline_mask, posed_outline

__all__ = ["SUSPECT_MOVIE_SHARE", "SUSPECT_SCORE", "FlyView", "body_template", "check_movie",
           "compared_masks", "frame_agreement", "model_masks", "wing_outlines"]

#: A frame whose worst camera agrees less than this with the fitted model is ``suspect``.
#: (On the family of generated movies, frames with errors beyond the accuracy floors score
#: lower; see docs/architecture.md, "Self-check".)
SUSPECT_SCORE = 0.75
#: A movie with more than this share of its checked frames ``suspect`` is not trusted as a
#: whole (``summary.json`` ``self_check``): a wrong wing model or hinge, shared by every
#: frame, fails many frames at once. (On the family, the three movies above it are its three
#: worst in wing pitch, 18-32° RMS; the rest stay at 5 % or below.)
SUSPECT_MOVIE_SHARE = 0.1


@dataclass(frozen=True, eq=False)
class FlyView:
    """One camera's fly silhouette as the self-check compares it, kept compactly from the
    per-frame pass (so that the check need not read and segment the movie again): the
    segmented window ``roi`` ``(r0, r1, c0, c1)``, the ``full`` mask inside it as packed bits,
    and the pin's pixels (``Silhouettes.pin``). It stands in for a
    :class:`hullrec.segment.Silhouettes` in :func:`compared_masks`."""

    roi: tuple[int, int, int, int]
    bits: np.ndarray
    pin: np.ndarray | None

    @classmethod
    def of(cls, sil) -> FlyView:
        """The view of one camera's :class:`hullrec.segment.Silhouettes`."""
        m, (r0, c0) = sil.crop("full")
        roi = (r0, r0 + m.shape[0], c0, c0 + m.shape[1])
        return cls(roi, np.packbits(m.astype(bool), axis=None), sil.pin)

    def crop(self, name: str = "full") -> tuple[np.ndarray, tuple[int, int]]:
        """The ``full`` mask (uint8 0/1) of the window, and the window's (row, col) offset."""
        if name != "full":
            raise KeyError(f"a FlyView keeps the full silhouette only, not {name!r}")
        r0, r1, c0, c1 = self.roi
        n = (r1 - r0) * (c1 - c0)
        return np.unpackbits(self.bits, count=n).reshape(r1 - r0, c1 - c0), (r0, c0)


def body_template(points: Sequence[np.ndarray], centroids: np.ndarray, rotations: np.ndarray,
                  voxel_mm: float, agree: float = 0.5) -> np.ndarray:
    """The body's voxels in body coordinates, where most sampled frames agree.

    Parameters
    ----------
    points : sequence of numpy.ndarray, each (n_k, 3)
        Body voxel centres of sampled frames (lab frame, mm).
    centroids : numpy.ndarray, shape (K, 3)
    rotations : numpy.ndarray, shape (K, 3, 3)
        Final body frames of those samples (columns ``x_b, y_b, z_b``); NaN where unknown.
    voxel_mm : float
    agree : float
        Share of the samples that must hold a voxel.

    Returns
    -------
    numpy.ndarray, shape (m, 3)
        Template voxel centres, body coordinates relative to the centroid (mm); empty when no
        sample was usable.
    """
    keys = []
    for p, c, r in zip(points, centroids, rotations, strict=True):
        if len(p) == 0 or not (np.isfinite(c).all() and np.isfinite(r).all()):
            continue
        local = (np.asarray(p) - c) @ r  # body coordinates
        keys.append(np.unique(np.rint(local / voxel_mm).astype(np.int64), axis=0))
    if not keys:
        return np.empty((0, 3))
    allk = np.concatenate(keys)
    uniq, count = np.unique(allk, axis=0, return_counts=True)
    return uniq[count >= agree * len(keys)] * voxel_mm


def wing_outlines(*, position: np.ndarray, rotation: np.ndarray, wings: dict, hinges: dict,
                  spans: dict, beta: float, planform: Planform,
                  n: int = 24) -> dict[str, np.ndarray]:
    """Outlines of the posed wing models, lab frame.

    Each wing is the reconstruction's model planform (:class:`hullrec.wingfit.Planform`)
    from its hinge along the span ``s`` and chord ``c`` of :func:`hullrec.angles.wing_vectors`.

    Parameters
    ----------
    position : numpy.ndarray, shape (3,)
        Body centroid (mm, lab frame).
    rotation : numpy.ndarray, shape (3, 3)
        Body frame (columns ``x_b, y_b, z_b``).
    wings : dict
        ``{"left": (phi, theta, eta), ...}`` (radians); a wing with a NaN angle or span is
        left out.
    hinges : dict
        Hinges in body coordinates from the centroid (mm).
    spans : dict
        Hinge-to-tip length of each wing model (mm).
    beta : float
        Stroke-plane angle (radians).
    planform : hullrec.wingfit.Planform
        The wing model.
    n : int
        Points along each edge.

    Returns
    -------
    dict of str to numpy.ndarray, shape (2n, 3)
        Per side: the leading edge from hinge to tip, then the trailing edge back (mm, lab
        frame); point 0 is the hinge and point ``n - 1`` the tip.
    """
    r_sp = stroke_plane_rotation(rotation, beta)
    out = {}
    for side, (phi, theta, eta) in wings.items():
        length = spans.get(side, np.nan)
        if not (np.isfinite([phi, theta, eta, length]).all()):
            continue
        s, c = wing_vectors(phi, theta, eta, r_sp, side)
        hinge = position + rotation @ np.asarray(hinges[side], float)
        out[side] = posed_outline(planform, hinge, s, c, length, n)
    return out


def model_masks(projections: np.ndarray, rois, *, position: np.ndarray,
                rotation: np.ndarray, template: np.ndarray, voxel_mm: float,
                wings: dict, hinges: dict, spans: dict, beta: float,
                planform: Planform) -> list[np.ndarray]:
    """Masks of the posed model in each camera's window.

    Parameters
    ----------
    projections : numpy.ndarray, shape (n_cams, 3, 4)
    rois : sequence of (r0, r1, c0, c1)
        Windows (the masks are of the windows' sizes).
    position : numpy.ndarray, shape (3,)
        Body centroid (mm, lab frame).
    rotation : numpy.ndarray, shape (3, 3)
        Body frame.
    template : numpy.ndarray, shape (m, 3)
        :func:`body_template`.
    voxel_mm : float
    wings : dict
        ``{"left": (phi, theta, eta), ...}`` (radians; NaN: the wing is left out).
    hinges : dict
        Hinges in body coordinates (mm).
    spans : dict
        Hinge-to-tip length of each wing model (mm).
    beta : float
        Stroke-plane angle (radians).
    planform : hullrec.wingfit.Planform
        The wing model.

    Returns
    -------
    list of numpy.ndarray, uint8
    """
    body = position + template @ rotation.T
    outlines = list(wing_outlines(position=position, rotation=rotation, wings=wings,
                                  hinges=hinges, spans=spans, beta=beta,
                                  planform=planform).values())
    out = []
    for p, (r0, r1, c0, c1) in zip(projections, rois, strict=True):
        m = np.zeros((r1 - r0, c1 - c0), np.uint8)
        if m.size == 0:  # a window outside the image
            out.append(m)
            continue
        if len(body):
            uv = _project(p, body) - [c0, r0]
            # each voxel covers its projected size: splat, then grow by half a voxel
            scale = pixels_per_mm(p, position) * voxel_mm
            ij = np.rint(uv).astype(int)
            ok = (ij[:, 0] >= 0) & (ij[:, 0] < m.shape[1]) & (ij[:, 1] >= 0) & \
                (ij[:, 1] < m.shape[0])
            m[ij[ok, 1], ij[ok, 0]] = 1
            k = max(3, int(np.ceil(scale)) | 1)
            m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, cv2.getStructuringElement(
                cv2.MORPH_ELLIPSE, (k, k)))
        for o in outlines:
            wing = outline_mask(p, o, (r0, r1, c0, c1))
            if wing is not None:
                m |= wing
        out.append(m)
    return out


def compared_masks(sil, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two masks :func:`frame_agreement` compares in one camera's window.

    Parameters
    ----------
    sil : hullrec.segment.Silhouettes
        The camera's silhouettes (legs already taken out).
    mask : numpy.ndarray, uint8, shape of the window
        The posed model (:func:`model_masks`).

    Returns
    -------
    silhouette, model : numpy.ndarray, uint8, shape of the window
        The fly's ``full`` silhouette and the model, both without the pin's pixels
        (``Silhouettes.pin``).
    """
    s, (r0, c0) = sil.crop("full")
    s, m = s.copy(), mask.copy()
    if sil.pin is not None and len(sil.pin):
        xy = np.rint(sil.pin).astype(int)
        inside = (xy[:, 1] - r0 >= 0) & (xy[:, 1] - r0 < s.shape[0]) & \
            (xy[:, 0] - c0 >= 0) & (xy[:, 0] - c0 < s.shape[1])
        s[xy[inside, 1] - r0, xy[inside, 0] - c0] = 0
        m[xy[inside, 1] - r0, xy[inside, 0] - c0] = 0
    return s, m


def frame_agreement(silhouettes, masks: Sequence[np.ndarray]) -> np.ndarray:
    """Dice score of each camera's silhouette against the model mask, shape (n_cams,).

    The silhouette is the fly's (``full``) without its thin dark parts (the pin, whose
    pixels are ``Silhouettes.pin``; legs were already taken out); NaN for an empty view
    (:func:`compared_masks`).
    """
    scores = []
    for sil, mask in zip(silhouettes, masks, strict=True):
        s, m = compared_masks(sil, mask)
        a, b = int(s.sum()), int(m.sum())
        scores.append(2 * int(np.sum(s & m)) / (a + b) if a + b else np.nan)
    return np.array(scores)


def _project(p: np.ndarray, x: np.ndarray) -> np.ndarray:
    h = x @ p[:, :3].T + p[:, 3]
    return h[:, :2] / h[:, 2:3]


def check_movie(recon, read, kinematics, template: np.ndarray, *, beta: float = np.pi / 4,
                views: np.ndarray | None = None, progress=None,
                kept: Mapping[int, Sequence[FlyView]] | None = None) -> np.ndarray:
    """Agreement of every frame's fitted model with its silhouettes.

    A camera whose image cuts the body, or does not hold it, is not compared in that frame
    (``views``): its silhouette is not the fly's.

    Parameters
    ----------
    recon : hullrec.reconstruct.FrameReconstructor
        The movie's fitted reconstructor (cameras, segmenters, settings).
    read : callable
        ``read(i)`` gives frame set ``i`` (one 2D frame per camera, calibration order).
    kinematics : hullrec.track.Kinematics
        The final kinematics.
    template : numpy.ndarray, shape (m, 3)
        :func:`body_template`.
    beta : float
        Stroke-plane angle (radians).
    views : numpy.ndarray of bool, shape (n_frames, n_cams), optional
        Which cameras to compare in each frame (default all); e.g. those whose image holds
        the whole body (:data:`hullrec.reconstruct.VIEWS` ``full``).
    progress : callable, optional
        Wraps the frame range (e.g. a tqdm bar).
    kept : mapping of int to list of FlyView, optional
        Frames' silhouettes kept from the per-frame pass; other frames are read and
        segmented again.

    Returns
    -------
    numpy.ndarray, shape (n_frames, n_cams)
        Dice scores (0..1); NaN where the body was not measured or the camera not compared.
    """
    cfg = recon.config
    kin = kinematics
    n = len(kin.pitch)
    out = np.full((n, len(recon.projections)), np.nan)
    rot = body_rotation(kin.yaw, kin.pitch, kin.roll)
    spans = {side: recon.wing_tip_extension * kin.span_mm[side] for side in ("left", "right")}
    frames = range(n) if progress is None else progress(range(n))
    for i in frames:
        if not (np.isfinite(kin.position[i]).all() and np.isfinite(rot[i]).all()):
            continue
        sil = kept.get(i) if kept is not None else None
        if sil is None:
            sil = recon.silhouettes(read(i), kin.position[i])
        masks = model_masks(recon.projections, [s.roi for s in sil],
                            position=kin.position[i], rotation=rot[i],
                            template=template, voxel_mm=cfg.voxel_mm,
                            wings={side: tuple(a[i] for a in kin.wings[side])
                                   for side in ("left", "right")},
                            hinges=kin.hinges, spans=spans, beta=beta,
                            planform=recon.wing_planform)
        out[i] = frame_agreement(sil, masks)
        if views is not None:
            out[i, ~np.asarray(views[i], bool)] = np.nan
    return out
