"""One frame set to one set of measured parts: track → segment → carve → parts.

:class:`FrameReconstructor` holds what is fixed for a movie (level cameras, one
:class:`~hullrec.segment.Segmenter` per camera, settings); calling it on the frames of one
instant returns :class:`~hullrec.parts.FrameParts` in the gravity-aligned lab frame.

A fly at the edge of the view: each camera's view of the body is ``full`` (inside the image,
clear of its border), ``cut`` (the body's dark blob touches the border), ``out`` (no blob, and
the fly, located by the other cameras, lies beyond the border) or ``lost`` (no blob where the
fly should be seen) (:data:`VIEWS`, :func:`locate_fly`). A frame is measured when the body is
fully inside at least two cameras and no camera lost it (status ``ok``, or ``partial`` when
some camera's view is cut or out); beyond an image border nothing is known, so that camera
does not carve there (:func:`hullrec.carve.carve`) and the measures taken from single 2D
silhouettes (the body axis, the pin's direction) leave a view that is not full out. A wing is
measured only when at least two cameras' images hold all of it and a third its root
(:meth:`FrameReconstructor.wing_views`, :func:`wing_constrained`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np

from calibration import Calibration, to_z_up, triangulate

from .carve import Hull, carve, pixels_per_mm, projection_matrices
from .config import ReconstructionConfig
from .parts import FrameParts, WingPart, measure_parts, silhouette_axis, silhouette_pin
from .segment import (
    BackgroundError,
    Segmenter,
    Silhouettes,
    estimate_background,
    fit_segmenter,
    pool_wing_levels,
    remove_legs,
    segment,
)
from .track import fit_hinge
from .wingfit import Planform, fit_wing, outline_mask, posed_outline

__all__ = [
    "VIEWS",
    "FrameReconstructor",
    "FrameResult",
    "body_rotation_of",
    "check_pin",
    "fit_hinges",
    "fit_planform",
    "fit_reconstructor",
    "flip_parts",
    "folded_lines",
    "line_hinges",
    "locate_fly",
    "orient_axis",
    "orient_frames",
    "outlines_agreement",
    "outlines_overlap",
    "predict_span",
    "sampled_wings",
    "stroke_plane_normal",
    "wing_constrained",
    "wing_side",
    "wing_spans",
]


#: A camera's view of the body in one frame set (:func:`locate_fly`).
VIEWS = ("full", "cut", "out", "lost")


@dataclass(frozen=True, eq=False)
class FrameResult:
    """What one frame set gives: the parts, and what went wrong if they are missing.

    ``status`` is ``"ok"`` (the body fully inside every camera's image), ``"partial"``
    (measured with the body fully inside at least two cameras' images, cut by the border of
    or outside the others'), ``"no-fly"`` (not found in some camera where it should be
    seen), ``"edge"`` (the body fully inside fewer than two cameras' images), or
    ``"no-body"`` (carving left no body).

    Attributes
    ----------
    views : tuple of str
        Each camera's view of the body (:data:`VIEWS`), calibration order; empty when not
        located.
    wing_views : (tuple of str, tuple of str)
        For wing parts ``a`` and ``b``: each camera's view of the wing, ``full``, ``cut`` or
        ``out`` (:meth:`FrameReconstructor.wing_views`); a wing that is not
        :func:`wing_constrained` is not measured. Empty where it was not checked (no hinges
        yet, or no wing).
    """

    parts: FrameParts
    status: str
    centre: np.ndarray
    hull: Hull | None = None
    silhouettes: list[Silhouettes] | None = None
    views: tuple[str, ...] = ()
    wing_views: tuple[tuple[str, ...], tuple[str, ...]] = ((), ())


def _dark_centroid(frame: np.ndarray, seg: Segmenter) -> tuple[np.ndarray, bool] | None:
    """Centroid (u, v) of the largest dark blob, and whether it touches the border.

    Found on every 4th pixel and row (the cube around the fly is millimetres wide; this only
    centres it), then refined on the full-resolution window around the blob.
    """
    g = seg.gain(frame)
    k = 4 if min(frame.shape) >= 128 else 1
    small = (frame[::k, ::k] < g * seg._dark[::k, ::k]).astype(np.uint8)
    n, _, stats, _ = cv2.connectedComponentsWithStats(small, connectivity=8)
    if n < 2:
        return None
    j = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[j, cv2.CC_STAT_AREA] * k * k < 6:
        return None
    x, y, w, h = stats[j, :4] * k
    H, W = frame.shape
    r0, r1 = max(0, y - k), min(H, y + h + k)
    c0, c1 = max(0, x - k), min(W, x + w + k)
    win = frame[r0:r1, c0:c1] < g * seg._dark[r0:r1, c0:c1]
    # the body touches the border when dark pixels lie on a window edge that is the image's
    edge = ((r0 == 0 and win[0].any()) or (r1 == H and win[-1].any())
            or (c0 == 0 and win[:, 0].any()) or (c1 == W and win[:, -1].any()))
    m = cv2.moments(win.astype(np.uint8), binaryImage=True)
    if m["m00"] < 6:
        return None
    return np.array([c0 + m["m10"] / m["m00"], r0 + m["m01"] / m["m00"]]), bool(edge)


def locate_fly(p: np.ndarray, frames: Sequence[np.ndarray], segs: Sequence[Segmenter]):
    """The fly's centre and each camera's view of its body.

    In each camera the largest dark blob is the body (:func:`_dark_centroid`): ``full`` when
    it lies clear of the image border, ``cut`` when it touches it. The centre is triangulated
    from the full views only (a cut blob's centroid is not the body's), or, with fewer than
    two, from every blob found. A camera without a blob is ``out`` when that centre projects
    outside its image, ``lost`` otherwise (or when there is no centre).

    Parameters
    ----------
    p : numpy.ndarray, shape (n_cams, 3, 4)
        Camera matrices (lab frame, OpenCV pixels).
    frames : sequence of numpy.ndarray, shape (H, W)
    segs : sequence of Segmenter

    Returns
    -------
    centre : numpy.ndarray, shape (3,), or None
        Lab frame (mm); None when fewer than two cameras found the fly.
    views : tuple of str
        One of :data:`VIEWS` per camera.
    """
    n = len(frames)
    uv = np.full((n, 1, 2), np.nan)
    views: list[str | None] = [None] * n
    for c, (f, s) in enumerate(zip(frames, segs, strict=True)):
        r = _dark_centroid(f, s)
        if r is not None:
            uv[c, 0], e = r
            views[c] = "cut" if e else "full"
    use = [c for c in range(n) if views[c] == "full"]
    if len(use) < 2:
        use = [c for c in range(n) if views[c] is not None]
    x = None
    if len(use) >= 2:
        x = triangulate(p[use], uv[use], refine=False).points[0]
        x = x if np.isfinite(x).all() else None
    for c in range(n):
        if views[c] is None:
            views[c] = "lost"
            if x is not None:
                h = p[c] @ np.append(x, 1.0)
                H, W = frames[c].shape
                if h[2] > 0:
                    u, v = h[:2] / h[2]
                    inside = -0.5 <= u <= W - 0.5 and -0.5 <= v <= H - 0.5
                    views[c] = "lost" if inside else "out"
    return x, tuple(views)


def wing_constrained(views: Sequence[str]) -> bool:
    """Whether a wing seen so (:meth:`FrameReconstructor.wing_views`) can be measured: at
    least two cameras' images hold all of it and at least three (every camera, with fewer)
    its root. Two silhouettes alone leave a thin wing's hull puffed into a ghost that the
    wing fit cannot turn right, and beside the body the two views' ghosts join the wing
    (on the ``--drift-out`` movie of the README: 25-30° RMS of wing pitch where the wing
    roots had left the third image, stroke errors up to 18° in the frames where the hinge
    was within a few pixels of its border)."""
    full = sum(v == "full" for v in views)
    seen = sum(v in ("full", "cut") for v in views)
    return full >= 2 and seen >= min(3, len(views))


def _frame_status(views: Sequence[str]) -> str:
    """The status of a located frame set from its cameras' views (see :class:`FrameResult`)."""
    if "lost" in views:
        return "no-fly"
    full = sum(v == "full" for v in views)
    if full < 2:
        return "edge"
    return "ok" if full == len(views) else "partial"


@dataclass(frozen=True, eq=False)
class FrameReconstructor:
    """Per-movie state of the per-frame chain.

    Attributes
    ----------
    projections : numpy.ndarray, shape (n_cams, 3, 4)
        Cameras in the gravity-aligned lab frame (OpenCV pixels).
    R_up : numpy.ndarray, shape (3, 3)
        ``X_lab = R_up @ X_calibration``.
    segmenters : tuple of Segmenter
    config : ReconstructionConfig
    names : tuple of str
    hinges : dict of str to numpy.ndarray, optional
        Wing hinges in body coordinates (mm from the body centroid); with them each wing's
        rotation is fitted to the silhouettes.
    use_pin : bool
        Take the roll from the pin (:func:`hullrec.parts.measure_parts`); False when the
        movie's thin dark part is not in the fly's plane of symmetry (no pin: a leg).
    pin_check : dict, optional
        What decided ``use_pin`` (:func:`check_pin`).
    planform : hullrec.wingfit.Planform, optional
        The movie's wing planform, measured by :func:`fit_planform`; default the
        configuration's starting values (an elliptical planform).
    tip_extension : float, optional
        The model wing reaches this factor times the hinge-to-hull-tip distance, measured with
        the planform by :func:`fit_planform`; default ``config.tip_extension``.
    """

    projections: np.ndarray
    R_up: np.ndarray
    segmenters: tuple[Segmenter, ...]
    config: ReconstructionConfig
    names: tuple[str, ...]
    hinges: dict | None = None
    use_pin: bool = True
    pin_check: dict | None = None
    planform: Planform | None = None
    tip_extension: float | None = None

    @property
    def wing_tip_extension(self) -> float:
        """The model wing's span over the hinge-to-hull-tip distance, in use."""
        return self.config.tip_extension if self.tip_extension is None else self.tip_extension

    @property
    def wing_planform(self) -> Planform:
        """The planform of the wing model in use."""
        if self.planform is not None:
            return self.planform
        return Planform(self.config.chord_ratio, self.config.leading_edge_fraction)

    def silhouettes(self, frames, centre) -> list[Silhouettes]:
        cfg = self.config
        half = cfg.cube_half_mm
        corners = centre + half * np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1)
                                            for k in (-1, 1)])
        out = []
        for p, f, s in zip(self.projections, frames, self.segmenters, strict=True):
            h = corners @ p[:, :3].T + p[:, 3]
            u, v = h[:, 0] / h[:, 2], h[:, 1] / h[:, 2]
            H, W = f.shape
            r0, r1 = int(max(0, np.floor(v.min()) - 2)), int(min(H, np.ceil(v.max()) + 3))
            c0, c1 = int(max(0, np.floor(u.min()) - 2)), int(min(W, np.ceil(u.max()) + 3))
            if r1 <= r0 or c1 <= c0:  # the cube is outside this image: nothing seen
                r0, c0 = min(r0, H), min(c0, W)
                z = np.zeros(f.shape, np.uint8)
                out.append(Silhouettes(z, z, z, roi=(r0, r0, c0, c0), pin=np.empty((0, 2)),
                                       unknown=s.unknown))
                continue
            sil = segment(f, s, roi=(r0, r1, c0, c1))
            out.append(remove_legs(sil, margin_px=max(1, s.open_px // 2)))
        return out

    def __call__(self, frames: Sequence[np.ndarray], *, prev_axis: np.ndarray | None = None,
                 wing_hint: dict | None = None, symmetry: bool = False,
                 frame: np.ndarray | None = None,
                 keep_hull: bool = False, keep_points: bool = False,
                 keep_silhouettes: bool = False) -> FrameResult:
        """Reconstruct one frame set (one 2D frame per camera, calibration order).

        Parameters
        ----------
        frames : sequence of numpy.ndarray, shape (H, W)
        prev_axis : numpy.ndarray, shape (3,), optional
            The previous frame's signed body axis: the new axis takes the sign nearest to it
            (head and tail by continuity). Without it the wing roots decide (they are anterior
            of the body centroid).
        wing_hint : dict, optional
            ``"left"``/``"right"`` to the wing's span (unit vector, body coordinates) that the
            previous frames predict (:func:`predict_span`): a second start of the wing fit
            (:meth:`fit_wings`).
        symmetry : bool
            Find the wings' plane of symmetry even when the pin gives the roll.
        frame : numpy.ndarray, shape (3, 3), optional
            The body frame to read the frame in (columns ``x_b``, ``y_b``, ``z_b``, lab;
            signed) instead of the frame's own reading: the wings are split by its sagittal
            plane and fitted about the hinges it places (a second reading of a frame whose
            own body frame left the frames around it, :func:`hullrec.track.direction_outliers`).
        keep_hull, keep_points, keep_silhouettes : bool
            Keep the hull, the wing voxels, the silhouettes in the result.
        """
        centre, views = locate_fly(self.projections, frames, self.segmenters)
        status = _frame_status(views)
        if centre is None:
            return FrameResult(FrameParts.missing(), "no-fly", np.full(3, np.nan),
                               views=views)
        if status in ("no-fly", "edge"):
            return FrameResult(FrameParts.missing(), status, centre, views=views)
        sil = self.silhouettes(frames, centre)
        cfg = self.config
        full, dark, body = ([s.carving("full") for s in sil], [s.carving("dark") for s in sil],
                            [s.carving("body") for s in sil])
        hull = carve(self.projections, full, centre=centre, half_size_mm=cfg.cube_half_mm,
                     voxel_mm=cfg.voxel_mm, levels=cfg.levels, dark=dark, body=body)
        full, dark = [s.full for s in sil], [s.dark for s in sil]
        # the 2D measures trust only the views that hold the whole body
        seen = [c for c, v in enumerate(views) if v == "full"]
        # each view's body kept to what the hull's body voxels support
        axis = pin = None  # (a given frame sets both axis and dorsal side)
        if frame is None:
            axis = silhouette_axis(self.projections[seen], [sil[c] for c in seen],
                                   support=hull.points[hull.body], voxel_mm=hull.voxel_mm)
            pin = silhouette_pin(self.projections[seen], [sil[c] for c in seen],
                                 margin_px=max(1, max(s.open_px for s in self.segmenters) // 2))
        parts = measure_parts(hull, axis=axis, pin_direction=pin, use_pin=self.use_pin,
                              symmetry=symmetry, near_voxels=cfg.near_voxels,
                              tip_fraction=cfg.tip_fraction, keep_points=keep_points,
                              hull_chord=self.hinges is None, frame=frame)
        if not np.isfinite(parts.centroid).all():
            return FrameResult(parts, "no-body", centre, hull if keep_hull else None,
                               views=views)
        if frame is None:
            parts = replace(parts, axis=orient_axis(parts, prev_axis))
        held = ((), ())
        if self.hinges is not None:
            parts = self.orient(parts, keep_axis=prev_axis is not None,
                                fixed=frame is not None)
            held = self.wing_views(parts)
            # a wing too few images hold is not constrained: not measured
            parts = replace(parts, **{key: WingPart.missing(getattr(parts, key).count)
                                      for key, v in zip(("a", "b"), held, strict=True)
                                      if v and not wing_constrained(v)})
            parts = self.fit_wings(parts, full, dark, hint=wing_hint)
        return FrameResult(parts, status, centre, hull if keep_hull else None,
                           sil if keep_silhouettes else None, views=views, wing_views=held)

    def wing_views(self, parts: FrameParts) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """Each camera's view of each wing (parts ``a``, ``b``): ``full``, ``cut`` or ``out``.

        The wing is taken as its model would be drawn from the hull: from the movie's hinge
        to :attr:`wing_tip_extension` × the hull's tip, the widest half-chord of the planform
        (``chord_ratio`` × span × the larger of the shares ahead of and behind the span) to
        any side of that line. ``full``: all of that projects inside the image (pixel
        centres 0 … W − 1, 0 … H − 1); ``cut``: its root does (the hinge, with the same
        half-chord around it); ``out``: not even that. Empty for a wing without a tip or a
        side.
        """
        rot = body_rotation_of(parts)
        out = []
        for key in ("a", "b"):
            w = getattr(parts, key)
            side = wing_side(parts, key, rot) if np.isfinite(rot).all() else None
            if side is None or not np.isfinite(w.tip).all():
                out.append(())
                continue
            hinge = parts.centroid + rot @ self.hinges[side]
            tip = hinge + self.wing_tip_extension * (w.tip - hinge)
            plan = self.wing_planform
            reach = (plan.chord_ratio * max(plan.leading_edge_fraction,
                                            1 - plan.leading_edge_fraction)
                     * float(np.linalg.norm(tip - hinge)))
            line = hinge + np.linspace(0.0, 1.0, 9)[:, None] * (tip - hinge)
            views = []
            for p, s in zip(self.projections, self.segmenters, strict=True):
                h = line @ p[:, :3].T + p[:, 3]
                uv = h[:, :2] / np.where(h[:, 2:] > 0, h[:, 2:], np.nan)
                margin = reach * pixels_per_mm(p, 0.5 * (hinge + tip))
                H, W = s.shape
                inside = np.all((uv >= margin) & (uv <= np.array([W - 1, H - 1]) - margin),
                                axis=1)
                views.append("full" if inside.all() else "cut" if inside[0] else "out")
            out.append(tuple(views))
        return out[0], out[1]

    def orient(self, parts: FrameParts, *, keep_axis: bool = False,
               margin_mm: float = 0.15, fixed: bool = False) -> FrameParts:
        """Read the frame's axis and dorsal side so that its wings meet the movie's hinges.

        The four readings (:data:`_FLIPS`) are scored by the distance of the wings' lines to
        the hinges (with a pin only the two that keep its dorsal side); the best is taken,
        except that with ``keep_axis`` (the axis signed by
        continuity with the previous frame) the axis is reversed only when that is better
        by ``margin_mm``, and with ``fixed`` (a body frame given) never. The margins are kept
        as votes for the movie-wide decision (:func:`hullrec.track.track`).
        """
        lines = folded_lines(parts)
        if not lines:
            return parts
        h = 0.5 * (np.asarray(self.hinges["left"]) + np.asarray(self.hinges["right"])
                   * [1.0, -1.0, 1.0])
        cost = _line_distance(h, lines)
        vote_x = float(min(cost[1], cost[3]) - min(cost[0], cost[2]))
        vote_z = float(min(cost[2], cost[3]) - min(cost[0], cost[1]))
        if parts.pin_found:  # the pin is dorsal: only the axis may turn
            vote_x, vote_z = float(cost[1] - cost[0]), float("nan")
            cost[[2, 3]] = np.inf
        k = 0 if fixed else int(np.argmin(cost))
        sx, sz = _FLIPS[k]
        if keep_axis and sx < 0 and vote_x > -margin_mm:
            sx, sz = 1, (1 if cost[0] <= cost[2] else -1)
        out = flip_parts(parts, sx, sz)
        return replace(out, axis_vote=sx * vote_x, dorsal_vote=sz * vote_z)

    def fit_wings(self, parts: FrameParts, full, dark, hint: dict | None = None) -> FrameParts:
        """Fit each wing's rotation about its span (hinge → hull tip) to the silhouettes.

        With ``config.span_shift_mm`` > 0 the span's direction is refined on the silhouettes
        too (:func:`hullrec.wingfit.fit_wing`; the tip keeps the hull's distance from the
        hinge). The fit starts from the hull's tip, which can be far off (at the stroke's
        reversals a hull puffed where the wing lies over the body or against the other wing:
        10-30°), and then ends on a wrong pose; so where ``hint`` gives the side's span the
        previous frames predict (body coordinates) and the fitted span lies more than
        ``config.wing_hint_deg`` from it, the wing is fitted again from the predicted span
        and the fit scoring better kept.

        Each wing's first fit leaves out the pixels clearly nearer the other wing's span.
        Where the two wings overlap in a view (at the stroke's reversals) that rule keeps the
        pixels of the other wing's chord that lie as near this wing's span, and the fit then
        favours a rotation that covers them, often the mirror image of the true one. So
        where the first fits' posed models overlap in any camera (:func:`outlines_overlap`),
        each wing is fitted again (span and rotations) with the other's posed model (its
        first fit, :func:`hullrec.wingfit.posed_outline`) explaining the pixels inside its
        projection. Each wing then keeps its first or its second fit: of the four pairs, the
        one whose two models together agree best with the silhouettes
        (:func:`outlines_agreement`; the first fits on a tie). Neither fit alone can tell
        which is right, since each is scored on its own pixels; the pair is judged on all of
        them, without a threshold. A second fit kept has its scores offset so that its best
        keeps the first fit's score: the level the tracking judges a wing by
        (``config.min_wing_score``) is then on one rule for every frame, while the
        rotations' differences, which the tracking chooses by, are the second fit's.
        """
        rot = body_rotation_of(parts)
        if not np.isfinite(rot).all():
            return parts
        sides = {key: side for key, side, _tip, _axis in _body_tips(parts)}
        ends = {key: (parts.centroid + rot @ self.hinges[side], getattr(parts, key).tip)
                for key, side in sides.items()}

        def fit(key, other, other_outline=None):
            hinge, tip = ends[key]
            # the hull's tip (its farthest voxels, averaged) falls short of the wing's end
            tip = hinge + self.wing_tip_extension * (tip - hinge)
            kw = dict(planform=self.wing_planform, other=ends.get(other),
                      other_outline=other_outline, n=2, max_shift_mm=self.config.span_shift_mm)
            moved, found = fit_wing(self.projections, full, dark, hinge, tip, **kw)
            guess = None if hint is None else hint.get(sides[key])
            if found and guess is not None and self.config.wing_hint_deg > 0:
                guess = rot @ np.asarray(guess, float)
                span = (moved - hinge) / np.linalg.norm(moved - hinge)
                if np.degrees(np.arccos(np.clip(span @ guess, -1.0, 1.0))) > \
                        self.config.wing_hint_deg:
                    again = fit_wing(self.projections, full, dark, hinge,
                                     hinge + np.linalg.norm(tip - hinge) * guess, **kw)
                    if again[1] and again[1][0][1] > found[0][1]:
                        moved, found = again
            return moved, found

        fits = {key: fit(key, other) for key, other in (("a", "b"), ("b", "a")) if key in ends}
        posed = self._posed(ends, fits)
        if len(posed) == 2 and outlines_overlap(self.projections, posed["a"], posed["b"]):
            # where the two models overlap in a view, each wing is fitted again, the other's
            # posed model (its first fit) explaining the pixels it covers
            again = {key: fit(key, other, posed[other])
                     for key, other in (("a", "b"), ("b", "a"))}
            fits = self._choose_fits(full, dark, ends, fits, posed, again)
        out = {}
        for key in ("a", "b"):
            w = getattr(parts, key)
            if key not in fits:
                out[key] = w
                continue
            moved, found = fits[key]
            hinge = ends[key][0]
            if found:
                # the silhouettes set the span's direction, the hull its length
                span = moved - hinge
                w = replace(w, tip=hinge + np.linalg.norm(w.tip - hinge) * span
                            / np.linalg.norm(span), chord=found[0][0], score=found[0][1])
            if len(found) > 1:
                w = replace(w, alt_chord=found[1][0], alt_score=found[1][1])
            out[key] = w
        return replace(parts, a=out["a"], b=out["b"])

    def _posed(self, ends: dict, fits: dict) -> dict:
        """Each fitted wing's posed model (:func:`hullrec.wingfit.posed_outline`), of its
        best fit, by key (a wing found by no fit is left out)."""
        out = {}
        for key, (moved, found) in fits.items():
            if found:
                hinge = ends[key][0]
                length = float(np.linalg.norm(moved - hinge))
                out[key] = posed_outline(self.wing_planform, hinge, (moved - hinge) / length,
                                         found[0][0], length)
        return out

    def _choose_fits(self, full, dark, ends: dict, first: dict, posed: dict,
                     again: dict) -> dict:
        """Of the wings' first fits and their second fits (each beside the other's first),
        the pair whose two models together agree best with the silhouettes
        (:func:`outlines_agreement`; a tie keeps the first fit). A second fit kept has its
        scores offset so that its best keeps the first fit's score."""
        second = self._posed(ends, again)
        options = [{"a": ka, "b": kb} for ka in ("first", "again") for kb in ("first", "again")
                   if (ka == "first" or "a" in second) and (kb == "first" or "b" in second)]
        models = {"first": posed, "again": second}
        agree = outlines_agreement(self.projections, full, dark,
                                   [[models[o["a"]]["a"], models[o["b"]]["b"]]
                                    for o in options])
        best = options[int(np.argmax(agree))]  # the first maximum: the first fits on a tie
        out = dict(first)
        for key, which in best.items():
            if which == "again":
                moved, found = again[key]
                level = first[key][1][0][1] - found[0][1]
                out[key] = (moved, [(c, sc + level) for c, sc in found])
        return out


def outlines_agreement(projections: np.ndarray, full: Sequence[np.ndarray],
                       dark: Sequence[np.ndarray], candidates) -> np.ndarray:
    """How well each of several sets of wing models, together, agrees with the silhouettes.

    Parameters
    ----------
    projections : numpy.ndarray, shape (n_cams, 3, 4)
        The cameras' projection matrices (lab frame, mm, to pixels).
    full, dark : sequence of numpy.ndarray, shape (h, w)
        Each camera's silhouette of the fly and of its body (non-zero inside).
    candidates : sequence of sequence of numpy.ndarray, shape (m, 3)
        Each candidate: closed outlines (mm, lab frame; :func:`hullrec.wingfit.posed_outline`).

    Returns
    -------
    numpy.ndarray, shape (len(candidates),)
        F1 of the candidate's outlines, filled and joined, against the wing pixels (fly, not
        body), on one window per camera (the box of every candidate's outlines): a model
        pixel on the body counts neither way, one off the fly against it, a wing pixel
        outside every outline against it. The pixel counts are pooled over the cameras, so
        a camera weighs by the wing's area in it. A camera in which some outline does not
        project as a polygon is passed over for every candidate; 0 where nothing is
        compared.
    """
    tp = np.zeros(len(candidates))
    miss = np.zeros(len(candidates))
    outlines = list({id(o): o for c in candidates for o in c}.values())
    if not outlines:
        return tp
    for p, f, d in zip(projections, full, dark, strict=True):
        box = _outline_box(p, outlines)
        if box is None:
            continue
        h, w = f.shape
        c0, r0 = np.clip(box[0].astype(int), 0, [w, h])
        c1, r1 = np.clip(box[1].astype(int), 0, [w, h])
        if c0 >= c1 or r0 >= r1:
            continue
        masks = {id(o): outline_mask(p, o, (r0, r1, c0, c1)) for o in outlines}
        if any(m is None for m in masks.values()):
            continue
        fly, body = f[r0:r1, c0:c1] > 0, d[r0:r1, c0:c1] > 0
        wing = fly & ~body
        for i, c in enumerate(candidates):
            model = (np.logical_or.reduce([masks[id(o)] for o in c]) if len(c)
                     else np.zeros_like(wing))
            hit = np.count_nonzero(model & wing)
            tp[i] += hit
            miss[i] += np.count_nonzero(model & ~fly) + np.count_nonzero(wing) - hit
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(tp > 0, 2 * tp / (2 * tp + miss), 0.0)


def outlines_overlap(projections: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two closed outlines (shape (m, 3), mm, lab frame) overlap in any camera's
    image plane (``projections``, shape (n_cams, 3, 4)): their projections, filled
    (:func:`hullrec.wingfit.outline_mask`), share a pixel. A camera in which either does not
    project as a polygon is passed over."""
    for p in projections:
        boxes = [_outline_box(p, [o]) for o in (a, b)]
        if any(box is None for box in boxes):
            continue
        (lo_a, hi_a), (lo_b, hi_b) = boxes
        c0, r0 = np.maximum(lo_a, lo_b)
        c1, r1 = np.minimum(hi_a, hi_b)
        if c0 >= c1 or r0 >= r1:
            continue
        masks = [outline_mask(p, o, (r0, r1, c0, c1)) for o in (a, b)]
        if all(m is not None for m in masks) and np.any(masks[0] & masks[1]):
            return True
    return False


def _outline_box(p: np.ndarray, outlines: Sequence[np.ndarray]):
    """The pixel box ``(lo, hi)`` (each ``(column, row)``, whole numbers, ``hi`` past the
    end) of closed outlines (each shape (m, 3), mm, lab frame) projected by ``p`` (shape
    (3, 4)); None where a point does not project to a finite pixel."""
    hom = np.concatenate([np.c_[o, np.ones(len(o))] for o in outlines]) @ p.T
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = hom[:, :2] / hom[:, 2:]
    if not len(uv) or not np.isfinite(uv).all():
        return None
    return np.floor(uv.min(0)), np.ceil(uv.max(0)) + 1


def _body_tips(parts: FrameParts) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """``(key, side, tip, axis)`` of each found wing, its tip (mm from the centroid) and axis
    in body coordinates; ``[]`` without a body frame."""
    rot = body_rotation_of(parts)
    if not np.isfinite(rot).all():
        return []
    out = []
    for key in ("a", "b"):
        w = getattr(parts, key)
        side = wing_side(parts, key, rot)
        if side is not None and np.isfinite(w.tip).all():
            out.append((key, side, rot.T @ (w.tip - parts.centroid), rot.T @ w.axis))
    return out


def wing_spans(parts: FrameParts, hinges: dict) -> dict:
    """Each found wing's span (unit vector from its hinge to its tip, body coordinates) by
    side; ``{}`` without a body frame."""
    out = {}
    for _key, side, tip, _axis in _body_tips(parts):
        span = tip - np.asarray(hinges[side], float)
        size = np.linalg.norm(span)
        if size > 0:
            out[side] = span / size
    return out


def predict_span(before: np.ndarray | None, last: np.ndarray) -> np.ndarray:
    """The next frame's span from the last two (unit vectors; ``before`` may be None): the
    last turned once more by the turn from ``before`` to it (a steady sweep)."""
    if before is None:
        return np.asarray(last, float)
    axis = np.cross(before, last)
    size = float(np.linalg.norm(axis))
    if size < 1e-9:
        return np.asarray(last, float)
    axis /= size
    angle = np.arctan2(size, float(np.dot(before, last)))
    return (np.cos(angle) * last + np.sin(angle) * np.cross(axis, last)
            + (1 - np.cos(angle)) * np.dot(axis, last) * axis)


def orient_axis(parts: FrameParts, prev_axis: np.ndarray | None = None) -> np.ndarray:
    """The body axis signed tail → head: by continuity, else by the wing roots."""
    a = parts.axis
    if prev_axis is not None and np.isfinite(prev_axis).all():
        return a if np.dot(a, prev_axis) >= 0 else -a
    votes = [np.dot(w.root - parts.centroid, a) for w in (parts.a, parts.b)
             if np.isfinite(w.root).all()]
    return -a if votes and np.mean(votes) < 0 else a


def body_rotation_of(parts: FrameParts) -> np.ndarray:
    """``[x_b, y_b, z_b]`` (columns) from a signed axis and the dorsal direction."""
    x = parts.axis
    z = parts.dorsal - np.dot(parts.dorsal, x) * x
    n = np.linalg.norm(z)
    if not np.isfinite(n) or n < 1e-9:
        return np.full((3, 3), np.nan)
    z = z / n
    return np.column_stack([x, np.cross(z, x), z])


def wing_side(parts: FrameParts, key: str, rot: np.ndarray) -> str | None:
    """``"left"`` or ``"right"`` for wing part ``key`` (``"a"`` is on the +sag_normal side)."""
    d = np.dot(parts.sag_normal, rot[:, 1])
    if not np.isfinite(d):
        return None
    a_left = d > 0
    return "left" if (key == "a") == a_left else "right"


#: The four readings of a frame's axis and dorsal side: (sign of x_b, sign of z_b).
_FLIPS = ((1, 1), (-1, 1), (1, -1), (-1, -1))


def folded_lines(parts: FrameParts) -> list[tuple[np.ndarray, np.ndarray]]:
    """The wings' lines (hull tip, principal axis) in body coordinates, right wing mirrored.

    Both wings then share one hinge, the left one: the fly is bilaterally symmetric. Under
    another reading of the frame (axis or dorsal side reversed, :data:`_FLIPS`) these
    coordinates change by ``(sx, 1, sz)`` only, whichever wing is which.
    """
    return [(m * tip, m * axis) for m, tip, axis in
            ((np.ones(3) if side == "left" else MIRROR, tip, axis)
             for _key, side, tip, axis in _body_tips(parts)) if np.isfinite(axis).all()]


def _line_distance(h: np.ndarray, lines, cap_mm: float = 0.6,
                   normal: np.ndarray | None = None) -> np.ndarray:
    """Summed distance (capped) of point ``h`` under each reading of :data:`_FLIPS` to the
    folded lines, shape (4,); with a stroke plane's ``normal`` (through ``h``, in the
    reading's body coordinates) each line's tip's distance from that plane (capped) too."""
    cost = np.zeros(len(_FLIPS))
    for tip, d in lines:
        for k, (sx, sz) in enumerate(_FLIPS):
            m = np.array([sx, 1.0, sz])
            r = m * h - tip
            cost[k] += min(float(np.linalg.norm(r - np.dot(r, d) * d)), cap_mm)
            if normal is not None:
                cost[k] += min(abs(float(np.dot(m * tip - h, normal))), cap_mm)
    return cost


def stroke_plane_normal(tips: np.ndarray, hinge: np.ndarray, trim: float = 3.0,
                        min_spread: float = 0.25) -> np.ndarray | None:
    """Unit normal of the wings' stroke plane: the plane through ``hinge`` nearest (least
    squares) to the wing tips.

    A flapping wing's tip sweeps a band about its hinge, fixed in the body, close to one
    plane (the stroke plane: its deviation out of it is small); seen from the hinge, the
    tips of all frames span that plane.

    Parameters
    ----------
    tips : numpy.ndarray, shape (n, 3)
        Wing tips (mm, body coordinates; the right wing's mirrored, as
        :func:`folded_lines`).
    hinge : numpy.ndarray, shape (3,)
    trim : float
        Tips farther from the plane than ``trim`` × the median distance are left out of its
        least-squares fit (a wrongly read frame's tips lie far from it).
    min_spread : float
        The tips must spread across the plane as well as along it: the second singular value
        of the kept ``tips - hinge`` at least this share of the first.

    Returns
    -------
    numpy.ndarray, shape (3,), or None
        None when the tips are too few or do not span a plane.

    Notes
    -----
    The wrongly read frames' tips lie in the stroke plane's mirror image, and can be a fifth
    of them or more: a least-squares plane of all the tips can fall between the two. So the
    plane is first chosen among those through the hinge and two of the tips (up to 40 tips
    spread through the list, every pair) as the one with the least median distance to all
    the tips (robust to up to half of them off it), then fitted by least squares to the
    tips near it, twice.
    """
    r = np.asarray(tips, float) - hinge
    r = r[np.isfinite(r).all(1)]
    if len(r) < 5:
        return None
    sub = r[np.unique(np.linspace(0, len(r) - 1, min(len(r), 40)).round().astype(int))]
    i, j = np.triu_indices(len(sub), 1)
    normals = np.cross(sub[i], sub[j])
    size = np.linalg.norm(normals, axis=1)
    # pairs of tips well apart as seen from the hinge (20° or more) fix a plane
    ok = size > np.sin(np.radians(20.0)) * np.linalg.norm(sub[i], axis=1) * \
        np.linalg.norm(sub[j], axis=1)
    if not ok.any():
        return None
    normals = normals[ok] / size[ok, None]
    normal = normals[int(np.argmin(np.median(np.abs(r @ normals.T), axis=0)))]
    for _ in range(2):
        dist = np.abs(r @ normal)
        keep = dist <= trim * max(float(np.median(dist)), 1e-6)
        if keep.sum() < 5:
            return None
        sv, axes = np.linalg.svd(r[keep], full_matrices=False)[1:]
        normal = axes[-1]
    return normal if sv[1] >= min_spread * sv[0] else None


def flip_parts(parts: FrameParts, sx: int, sz: int) -> FrameParts:
    """The frame read with its axis (``sx = -1``) or dorsal side (``sz = -1``) reversed."""
    return replace(parts, axis=sx * parts.axis, dorsal=sz * parts.dorsal)


def orient_frames(parts: Sequence[FrameParts], iterations: int = 8):
    """One reading per sampled frame such that the wings meet at one body-fixed hinge pair
    and sweep one body-fixed stroke plane.

    Wing hinges are fixed in the body, anterior of the body centroid and dorsal of it (on
    the thorax). Per frame the axis and the dorsal side are each ambiguous; the readings
    (:data:`_FLIPS`) are chosen jointly with the hinge: the hinge nearest to all wing lines
    (:func:`hullrec.track.fit_hinge`), then each frame's reading nearest to that hinge, in
    turn. Near the stroke's reversals, with both wings ahead of the body or behind it, a
    reading turned over can put the wings' lines as near to the hinge, and a few frames at
    one phase of the wingbeat were read upside down or back to front; so then the tips'
    distance from the stroke plane (:func:`stroke_plane_normal`, through the hinge, fitted
    to all frames' tips) is added to each reading's cost, and the readings chosen again in
    turn: a turned-over frame's reversal tips lie far from the plane, while in mid-stroke,
    where the plane does not tell the readings apart, the lines do. Of the four
    mirror-image solutions the one with the hinge anterior and dorsal is taken.

    Returns
    -------
    flips : list of (int, int)
        The reading of each frame.
    hinge : numpy.ndarray, shape (3,)
        The left hinge (body coordinates, mm); NaN if too few wings were seen.
    agreement : float
        Share of the frames whose own best reading is the chosen one.
    """
    lines = [folded_lines(p) for p in parts]
    flips = [(1, 1)] * len(parts)
    h, normal = np.full(3, np.nan), None
    for with_plane in (False, True):
        for _ in range(iterations):
            tips, dirs = [], []
            for ls, (sx, sz) in zip(lines, flips, strict=True):
                m = np.array([sx, 1.0, sz])
                tips += [m * t for t, _ in ls]
                dirs += [m * d for _, d in ls]
            if len(tips) < 3:
                return flips, np.full(3, np.nan), float("nan")
            h = fit_hinge(np.array(tips), np.array(dirs))
            if not np.isfinite(h).all():
                return flips, h, float("nan")
            normal = stroke_plane_normal(np.array(tips), h) if with_plane else None
            new = [_best_reading(h, ls, p.pin_found, normal) if ls else f
                   for ls, f, p in zip(lines, flips, parts, strict=True)]
            if new == flips:
                break
            flips = new
    # the mirror images of the solution: take the hinge anterior and dorsal (a pin, which is
    # dorsal, already fixed the dorsal side of its frames)
    pinned = any(p.pin_found for p in parts)
    gx, gz = (1 if h[0] >= 0 else -1), (1 if h[2] >= 0 or pinned else -1)
    flips = [(sx * gx, sz * gz) for sx, sz in flips]
    h = h * [gx, 1, gz]
    normal = None if normal is None else normal * [gx, 1, gz]
    seen = [ls for ls in lines if ls]
    agree = float(np.mean([_best_reading(h, ls, p.pin_found, normal) == f
                           for ls, f, p in zip(lines, flips, parts, strict=True) if ls])) \
        if seen else float("nan")
    return flips, h, agree


def _best_reading(h: np.ndarray, lines, pinned: bool,
                  normal: np.ndarray | None = None) -> tuple[int, int]:
    """The reading whose wings pass nearest the hinge (and with a stroke plane's ``normal``,
    whose tips lie nearest that plane; with a pin, the dorsal side is the pin's: only the
    axis may turn)."""
    cost = _line_distance(h, lines, normal=normal)
    if pinned:
        cost[[2, 3]] = np.inf
    return _FLIPS[int(np.argmin(cost))]


def _refine_hinge(h0: np.ndarray, score, steps=(0.08, 0.04, 0.02),
                  max_moves: int = 50) -> np.ndarray:
    """Hinge (body coordinates) that maximises ``score``: coordinate search, then a quadratic.

    At each step length the search moves (one coordinate by one step) while a move improves
    the score, up to ``max_moves`` times (a bound on the cost only: 4 mm at the first step;
    a cap of 6 moves once stopped the search of the family's draw 21 0.84 mm from its start,
    its whole allowance, 0.2 mm from the drawn hinge, where searching on ends 0.1 mm from
    it, scoring better); it stops on a plateau of the (sampled, so slightly rough) score. A
    quadratic fitted to the score on 19 points around its end (spacing the last step) puts
    the peak between them, and is taken if the score there is higher. Each point (the same
    floats) is scored once: a move's trials hold the point it came from, and the quadratic's
    axis points are the last trials around its end, and a score fits the wing model in every
    sampled frame.
    """
    seen: dict = {}

    def once(h):
        key = np.asarray(h, float).tobytes()
        if key not in seen:
            seen[key] = score(h)
        return seen[key]

    h, best = h0.copy(), once(h0)
    for step in steps:
        for _ in range(max_moves):
            trials = [h + sgn * step * e for e in np.eye(3) for sgn in (1, -1)]
            vals = [once(t) for t in trials]
            k = int(np.argmax(vals))
            if vals[k] <= best:
                break
            h, best = trials[k], vals[k]
    # centre, the 6 axis neighbours and the 12 edge midpoints of the cube around h
    offsets = np.array([o for o in np.ndindex(3, 3, 3)
                        if sum(abs(v - 1) for v in o) <= 2], float) - 1
    vals = np.array([best if not o.any() else once(h + steps[-1] * o) for o in offsets])
    x, y, z = offsets.T
    design = np.column_stack([np.ones(len(x)), x, y, z, x * x, y * y, z * z, x * y, x * z,
                              y * z])
    c = np.linalg.lstsq(design, vals, rcond=None)[0]
    hess = np.array([[2 * c[4], c[7], c[8]], [c[7], 2 * c[5], c[9]], [c[8], c[9], 2 * c[6]]])
    if np.all(np.linalg.eigvalsh(hess) < 0):
        peak = np.linalg.solve(hess, -c[1:4])
        if np.all(np.abs(peak) <= 1.0):
            trial = h + steps[-1] * peak
            if once(trial) > best:
                h = trial
    return h


#: A sampled wing whose hull tip lies nearer its hinge than this share of the median is not
#: whole in its hull (folded against the body or the other wing, seen edge-on): it is left
#: out of the readings and of the hinge and planform fits (:func:`sampled_wings`).
SHORT_WING = 0.75


def _short_wings(parts: Sequence[FrameParts], hinge: np.ndarray,
                 share: float = SHORT_WING) -> list[FrameParts]:
    """``parts`` (as read) with each wing whose tip lies nearer its hinge (``hinge`` the
    left one, mirrored for the right) than ``share`` × the median of all the wings' reach
    marked missing."""
    hinges = {"left": hinge, "right": MIRROR * hinge}
    reach = {(i, key): float(np.linalg.norm(tip - hinges[side]))
             for i, p in enumerate(parts) for key, side, tip, _axis in _body_tips(p)}
    if not reach or not np.isfinite(hinge).all():
        return list(parts)
    least = share * float(np.median(list(reach.values())))
    out = []
    for i, p in enumerate(parts):
        gone = {key: WingPart.missing(getattr(p, key).count) for key in ("a", "b")
                if reach.get((i, key), np.inf) < least}
        out.append(replace(p, **gone) if gone else p)
    return out


def sampled_wings(samples: list) -> dict:
    """Each side's sampled wings, read consistently (:func:`orient_frames`): a dict of
    ``"left"``/``"right"`` to lists of ``(centroid, body rotation, wing part, silhouettes,
    the other wing's part or None)``, one per frame result of ``samples`` where that wing was
    found; what :func:`line_hinges`, :func:`fit_hinges` and :func:`fit_planform` work on.

    A wing whose hull reaches less than :data:`SHORT_WING` of the others' median from the
    hinge is not whole in its hull, and its line can read its frame back to front (at the
    stroke's reversals, on the family's draws 08, 11 and 13: every one of their misread
    sampled frames): such wings are left out, and the frames read again without them.

    Raises
    ------
    segment.BackgroundError
        A wing found in fewer than three frames.
    """
    parts = [r.parts for r in samples]
    flips, h, _agree = orient_frames(parts)
    read = [flip_parts(p, *f) for p, f in zip(parts, flips, strict=True)]
    whole = _short_wings(read, h)
    if any(a is not b for a, b in zip(whole, read, strict=True)):
        # the same frames, unread, without their short wings
        whole = [flip_parts(w, *f) for w, f in zip(whole, flips, strict=True)]
        flips = orient_frames(whole)[0]
        read = [flip_parts(p, *f) for p, f in zip(whole, flips, strict=True)]
    samples = [replace(r, parts=p) for r, p in zip(samples, read, strict=True)]
    per_side = {"left": [], "right": []}
    for r in samples:
        p = r.parts
        found = {side: getattr(p, key) for key, side, _tip, _axis in _body_tips(p)}
        for side, w in found.items():
            per_side[side].append((p.centroid, body_rotation_of(p), w, r.silhouettes,
                                   found.get(_OTHER[side])))
    for side, items in per_side.items():
        if len(items) < 3:
            raise BackgroundError(f"the {side} wing was found in too few frames "
                                  f"({len(items)}) to locate its hinge")
    return per_side


def _wing_score(recon: FrameReconstructor, items: list, h: np.ndarray,
                planform: Planform, extension: float | None = None, *,
                free_span: bool = False, other_hinge: np.ndarray | None = None) -> float:
    """Mean silhouette fit of the model wing of ``planform`` from the body-fixed hinge ``h``
    to ``extension`` (default :attr:`FrameReconstructor.wing_tip_extension`) × the hull's tip,
    its rotation fitted per frame; with ``free_span`` its span's direction too, as in
    :meth:`FrameReconstructor.fit_wings` (:func:`hullrec.wingfit.fit_wing`). With
    ``other_hinge`` (the other side's hinge, body coordinates) the pixels nearer the other
    wing of the frame (from that hinge to its hull's tip) are not this wing's, as in the
    per-frame fit's first pass: counted as this wing's they would favour a planform that
    reaches over them, wherever the two wings come close (on the family's draw 04, a chord
    ratio of 0.32 against the drawn 0.22). (The per-frame fit's second pass, beside the other
    wing's posed model where the two overlap, is not made here.)"""
    cfg = recon.config
    ext = recon.wing_tip_extension if extension is None else extension
    total = 0.0
    for c, rot, w, sil, w_other in items:
        hinge = c + rot @ h
        tip = hinge + ext * (w.tip - hinge)
        other = None
        if other_hinge is not None and w_other is not None:
            other = (c + rot @ other_hinge, w_other.tip)
        # (fit_chord is this with the span kept)
        found = fit_wing(recon.projections, [s.full for s in sil], [s.dark for s in sil],
                         hinge, tip, planform=planform, other=other, n=1,
                         max_shift_mm=cfg.span_shift_mm if free_span else 0.0,
                         coarse_deg=cfg.hinge_sweep_deg, fine_deg=3.0)[1]
        total += found[0][1] if found else 0.0
    return total / len(items)


#: Body coordinates mirrored through the fly's plane of symmetry (``y`` → ``-y``).
MIRROR = np.array([1.0, -1.0, 1.0])
#: Each wing side's other side.
_OTHER = {"left": "right", "right": "left"}


def line_hinges(wings: dict) -> dict:
    """Each wing's hinge (body coordinates, mm) as the point nearest to all its sampled span
    lines (hull tip along the wing's axis, :func:`hullrec.track.fit_hinge`; ``wings`` from
    :func:`sampled_wings`): the start of :func:`fit_hinges`."""
    out = {}
    for side, items in wings.items():
        tips = np.array([rot.T @ (w.tip - c) for c, rot, w, *_ in items])
        dirs = np.array([rot.T @ w.axis for c, rot, w, *_ in items])
        h0 = fit_hinge(tips, dirs)
        if not np.isfinite(h0).all():
            h0 = np.median([rot.T @ (w.root - c) for c, rot, w, *_ in items], axis=0)
        out[side] = h0
    return out


def fit_hinges(recon: FrameReconstructor, wings: dict, start: dict | None = None,
               steps=(0.08, 0.04, 0.02)) -> dict:
    """Wing hinges in body coordinates from the sampled wings (:func:`sampled_wings`).

    A fly is bilaterally symmetric and its body frame's ``y`` axis is the normal of its plane
    of symmetry, so the two hinges are mirror images, ``(x, ±y, z)``: one point is searched
    for both wings. From ``start`` (default :func:`line_hinges`; the mean of the left hinge
    and the mirrored right one), a coordinate search that maximises how well the wing model
    (of ``recon.wing_planform``), turned about the span from that hinge to the hull's tip,
    fits the silhouettes of both wings (:func:`hullrec.wingfit.fit_chord`, the mean over the
    sampled frames of both).
    """
    start = start if start is not None else line_hinges(wings)
    h0 = 0.5 * (np.asarray(start["left"], float) + MIRROR * np.asarray(start["right"], float))

    def score(h):
        return float(np.mean([_wing_score(recon, wings[side], mine, recon.wing_planform,
                                          other_hinge=theirs)
                              for side, mine, theirs in (("left", h, MIRROR * h),
                                                         ("right", MIRROR * h, h))]))

    h = _refine_hinge(h0, score, steps)
    return {"left": h, "right": MIRROR * h}


#: Bounds of the measured wing shape: the planform's (:class:`hullrec.wingfit.Planform`) chord
#: ratio (widest chord / span), leading-edge share, base and tip exponents, and the tip
#: extension (the model's span over the hinge-to-hull-tip distance).
PLANFORM_BOUNDS = ((0.12, 0.5), (0.0, 0.5), (0.2, 1.5), (0.2, 1.5), (1.0, 1.35))
#: The coarse grid of :func:`fit_planform` (chord ratio and leading-edge share of an
#: elliptical planform, within the bounds).
PLANFORM_GRID = (np.arange(0.16, 0.45, 0.06), np.arange(0.05, 0.5, 0.1))


def fit_planform(recon: FrameReconstructor, wings: dict, hinges: dict, *,
                 start: tuple[Planform, float] | None = None,
                 steps=((0.02, 0.05, 0.15, 0.15, 0.03),)) -> tuple[Planform, float, float]:
    """The wing planform, and how far the wing reaches beyond the hull's tip, that best
    explain the movie's silhouettes.

    The wing model's five shape numbers (:class:`hullrec.wingfit.Planform`: the chord ratio,
    the share of the chord ahead of the hinge-to-tip line, the exponents of its taper to the
    root and to the tip; and the tip extension, its span over the hinge-to-hull-tip distance:
    a hull's tip falls short of the wing's end, the more so the more pointed the tip) are
    chosen for the best mean fit of both wings, each posed per frame from its hinge as the
    frames are (:meth:`FrameReconstructor.fit_wings`: the span's direction refined on the
    silhouettes too; on the hull's tip alone, which leans toward the wider side of the chord,
    a planform with too much of its chord ahead of the span fitted better): without
    ``start``, the best elliptical planform of the grid
    :data:`PLANFORM_GRID` (at ``recon``'s tip extension), then (and from ``start``, a
    planform and an extension) a coordinate search by ``steps`` (one step per number) within
    :data:`PLANFORM_BOUNDS`. A share ``f`` and ``1 - f`` describe the same wing turned over,
    so the share is kept ≤ 0.5 (the leading edge is the edge nearer the hinge-to-tip line).

    Returns
    -------
    planform : hullrec.wingfit.Planform
    tip_extension : float
    score : float
        The mean fit (0..1) it reaches.
    """
    seen = {}

    def trial(pf, every=1):
        pf = tuple(round(float(np.clip(v, *b)), 4) for v, b in zip(pf, PLANFORM_BOUNDS,
                                                                   strict=True))
        if (pf, every) not in seen:
            seen[pf, every] = float(np.mean([_wing_score(recon, items[::every], hinges[side],
                                                         Planform(*pf[:4]), pf[4],
                                                         free_span=True,
                                                         other_hinge=hinges[_OTHER[side]])
                                             for side, items in wings.items()]))
        return pf

    if start is None:  # the grid on every other sampled frame (its steps are coarse)
        ext = recon.wing_tip_extension
        best = max((trial((cr, f, 0.5, 0.5, ext), 2) for cr in PLANFORM_GRID[0]
                    for f in PLANFORM_GRID[1]), key=lambda pf: seen[pf, 2])
    else:
        plan, ext = start
        best = (plan.chord_ratio, plan.leading_edge_fraction, plan.base_exponent,
                plan.tip_exponent, ext)
    best = trial(best)
    for step in steps:
        moved = True
        while moved:
            moved = False
            for k in range(len(best)):
                for sgn in (1, -1):
                    pf = list(best)
                    pf[k] += sgn * step[k]
                    pf = trial(pf)
                    if seen[pf, 1] > seen[best, 1] + 1e-4:
                        best, moved = pf, True
                        break
    return Planform(*best[:4]), best[4], seen[best, 1]


def fit_reconstructor(calibration: Calibration, samples: Sequence[Sequence[np.ndarray]],
                      config: ReconstructionConfig | None = None) -> FrameReconstructor:
    """Fit the per-movie models (backgrounds, contrast levels, pin opening, wing hinges).

    Parameters
    ----------
    calibration : Calibration
        Cameras in calibration order (any frame; ``up`` is used to level it).
    samples : sequence of frame sets
        Frame sets spread through the movie (each one 2D frame per camera, calibration
        order), e.g. from :meth:`pipeline.moviedir.Movie.sample`; 30 or more.
    config : ReconstructionConfig, optional

    Raises
    ------
    segment.BackgroundError
        No fly in some camera, or wings found too rarely (the message says which).
    """
    cfg = config or ReconstructionConfig()
    level, r_up = to_z_up(calibration)
    p = projection_matrices(level.dlt)
    if len(samples) < 3:
        raise BackgroundError("need at least 3 frame sets to model the background")
    stacks = [[fs[c] for fs in samples] for c in range(len(calibration.cameras))]
    idx = np.arange(len(samples))
    segs = []
    for c, cam in enumerate(calibration.cameras):
        frames = np.stack(stacks[c])
        bg = estimate_background(frames, cfg.background_percentile)
        segs.append(fit_segmenter(frames, bg, open_px=0, full_fraction=cfg.full_fraction,
                                  name=cam.name))
    segs = pool_wing_levels(segs, cfg.full_fraction)
    # pin-opening disk from the image scale at the fly
    centres = []
    for i in range(len(idx)):
        x, _ = locate_fly(p, [stacks[c][i] for c in range(len(segs))], segs)
        if x is not None:
            centres.append(x)
    if centres:
        where = np.median(centres, axis=0)
        px_per_mm = [pixels_per_mm(pc, where) for pc in p]
    else:
        px_per_mm = [pixels_per_mm(pc, np.zeros(3)) for pc in p]
    segs = [replace(s, open_px=max(3, round(cfg.pin_open_mm * k) | 1))
            for s, k in zip(segs, px_per_mm, strict=True)]
    recon = FrameReconstructor(projections=p, R_up=r_up, segmenters=tuple(segs), config=cfg,
                               names=calibration.names)
    frame_sets = [[stacks[c][i] for c in range(len(segs))] for i in range(len(idx))]
    step = max(1, len(idx) // cfg.hinge_frames)
    first = [recon(fs, symmetry=True, keep_silhouettes=i % step == 0)
             for i, fs in enumerate(frame_sets)]
    check = check_pin([r.parts for r in first if r.status == "ok"])
    recon = replace(recon, use_pin=check["used"], pin_check=check)
    # the hinge frames as already reconstructed, unless the pin check changed the reading
    samples = [first[i] if recon.use_pin else recon(frame_sets[i], keep_silhouettes=True)
               for i in range(0, len(idx), step)]
    samples = [r for r in samples if r.status == "ok"]
    # the planform from the silhouettes (a coarse grid at the span lines' hinges), the hinges
    # with it, and the planform refined at those
    wings = sampled_wings(samples)
    start = line_hinges(wings)
    planform, ext, _ = fit_planform(recon, wings, start, steps=())
    recon = replace(recon, planform=planform, tip_extension=ext)
    recon = replace(recon, hinges=fit_hinges(recon, wings, start=start))
    planform, ext, _ = fit_planform(recon, wings, recon.hinges, start=(planform, ext))
    return replace(recon, planform=planform, tip_extension=ext)


def check_pin(parts: Sequence[FrameParts], max_angle_deg: float = 10.0,
              min_share: float = 0.25, ventral_margin_mm: float = 0.05) -> dict:
    """Whether the thin dark part taken for the pin is one: it must lie in the plane of
    symmetry of the wings.

    A pin stands in the sagittal plane; a leg (of a fly without a pin) or a tether does not.
    A pin is glued to the notum, dorsal; legs hang under the thorax, and one near the midline
    can lie in the sagittal plane too. The roll from the pin is used when the pin is found in
    at least ``min_share`` of the sampled frames, its plane is within ``max_angle_deg``
    (median) of the wings' plane of symmetry (:func:`hullrec.parts.symmetry_normal`), and the
    wing hinges, located with the dorsal side the pin gives (:func:`orient_frames`), come out
    dorsal of the body centroid: a "pin" on the side away from the hinges (by more than
    ``ventral_margin_mm``, about two voxels, so that noise around a hinge level with the
    centroid does not decide) is a leg.

    Returns
    -------
    dict
        ``used`` (bool), ``found_share`` (of the frames), ``angle_deg`` (median, or None),
        ``hinge_dorsal_mm`` (the hinge's height above the centroid with the pin's dorsal
        side, or None), ``reason``.
    """
    found = [p for p in parts if p.pin_found]
    share = len(found) / max(len(parts), 1)
    angles = [np.degrees(np.arccos(min(1.0, abs(float(np.dot(p.sag_normal,
                                                                  p.symmetry_normal))))))
              for p in found if np.isfinite(p.symmetry_normal).all()
              and np.isfinite(p.sag_normal).all()]
    angle = float(np.median(angles)) if angles else None
    height = None
    if found:
        h = orient_frames(found)[1]
        height = float(h[2]) if np.isfinite(h).all() else None
    if share < min_share:
        used, why = False, f"a pin in {100 * share:.0f} % of the sampled frames only"
    elif angle is None:
        used, why = True, "the pin (no plane of symmetry to check it against)"
    elif angle > max_angle_deg:
        used, why = False, (f"the thin dark part lies {angle:.0f}° out of the plane of "
                            "symmetry: not a pin (the roll comes from the wings' symmetry)")
    elif height is not None and height < -ventral_margin_mm:
        used, why = False, (f"the thin dark part is on the ventral side (the wing hinges lie "
                            f"{-height:.2f} mm below the centroid when it is taken as dorsal): "
                            "a leg, not a pin (the roll comes from the wings' symmetry)")
    else:
        used, why = True, f"the pin, {angle:.1f}° from the plane of symmetry"
    return {"used": used, "found_share": round(share, 3),
            "angle_deg": None if angle is None else round(angle, 2),
            "hinge_dorsal_mm": None if height is None else round(height, 4), "reason": why}
