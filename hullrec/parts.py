"""Parts of one frame's hull: body, pin, and the wings on either side of the sagittal plane.

Per frame (pure geometry, lab frame, mm):

- **body**: voxels inside every body silhouette (the pin and legs were opened away in 2D);
  centroid, and long axis from the 2D silhouettes' axes (:func:`silhouette_axis`; head and
  tail are resolved over time, in :mod:`hullrec.track`);
- **pin**: voxels inside every dark silhouette but not the body, away from the body surface;
  the largest connected group, when it is a rod (:func:`elongation`; a compact dark group is
  no pin). It lies in the sagittal plane on the dorsal side, which gives the body's roll;
- **wings**: the remaining voxels, away from the body and pin, split by the sagittal plane
  (spanned by the long axis and the pin's direction; without a pin, or when the movie's
  pin turned out not to be one, the plane about which the wing voxels are most nearly mirror
  images, :func:`symmetry_normal`). For each side: tip (mean of the farthest voxels),
  principal axis, root (the voxels nearest the hinge end), chord direction (the longest
  voxel pair across the span in the outer part of the wing, as the lab's pipeline did), voxel
  count.

Sides are labelled ``a``/``b`` by the sign of ``n_sag``; which one is left follows once head
and tail are known (``y_b = z_b × x_b``).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from .carve import Hull, _project, pixels_per_mm
from .segment import pin_pixels

__all__ = ["FrameParts", "WingPart", "elongation", "measure_parts", "silhouette_axis",
           "silhouette_pin", "supported_mask", "symmetry_normal"]

NAN3 = np.full(3, np.nan)


@dataclass(frozen=True)
class WingPart:
    """One wing's voxels summarised (lab frame, mm; unit vectors).

    ``tip`` is the mean of the wing's farthest voxels; once the wing is fitted to the
    silhouettes (:meth:`hullrec.reconstruct.FrameReconstructor.fit_wings`) its direction from
    the hinge is the fit's, at the same distance. ``score`` is the silhouette fit of the chord
    (0..1, :mod:`hullrec.wingfit`), NaN when the chord comes from the hull alone;
    ``alt_chord``/``alt_score`` the runner-up rotation.
    """

    count: int
    tip: np.ndarray
    axis: np.ndarray
    root: np.ndarray
    chord: np.ndarray
    points: np.ndarray | None = None
    score: float = float("nan")
    alt_chord: np.ndarray = field(default_factory=lambda: NAN3.copy())
    alt_score: float = float("nan")

    @classmethod
    def missing(cls, count: int = 0) -> WingPart:
        return cls(count, NAN3, NAN3, NAN3, NAN3)


@dataclass(frozen=True)
class FrameParts:
    """The measured parts of one frame.

    Attributes
    ----------
    centroid : numpy.ndarray, shape (3,)
        Body centroid (mm).
    axis : numpy.ndarray, shape (3,)
        Unit long axis, sign arbitrary (see :mod:`hullrec.track`).
    sag_normal : numpy.ndarray, shape (3,)
        Unit normal of the sagittal plane; side ``a`` is the positive side.
    dorsal : numpy.ndarray, shape (3,)
        Unit dorsal direction (⊥ axis), from the pin (or the wing roots without a pin).
    pin_found : bool
    body_count, pin_count : int
    a, b : WingPart
    symmetry_normal : numpy.ndarray, shape (3,)
        Normal of the plane through the long axis about which the wing voxels are most
        nearly mirror images (:func:`symmetry_normal`); NaN without both wings.
    axis_vote, dorsal_vote : float
        Once the hinges are known (:meth:`hullrec.reconstruct.FrameReconstructor.orient`):
        how much farther (mm) the wings' lines pass from the hinges with the axis, or the
        dorsal side, reversed; positive when this reading is the better. NaN: no vote.
    """

    centroid: np.ndarray
    axis: np.ndarray
    sag_normal: np.ndarray
    dorsal: np.ndarray
    pin_found: bool
    body_count: int
    pin_count: int
    a: WingPart
    b: WingPart
    symmetry_normal: np.ndarray = field(default_factory=lambda: NAN3.copy())
    axis_vote: float = float("nan")
    dorsal_vote: float = float("nan")

    @classmethod
    def missing(cls) -> FrameParts:
        return cls(NAN3, NAN3, NAN3, NAN3, False, 0, 0, WingPart.missing(), WingPart.missing())


def _unit(v):
    n = np.linalg.norm(v)
    return v / n if n > 0 else np.full(3, np.nan)


def _near(query: np.ndarray, ref: np.ndarray, shape, radius: int) -> np.ndarray:
    """Whether each query voxel index lies within ``radius`` voxels of a reference voxel.

    A boolean grid over the reference voxels' bounding box (plus ``radius``) is marked and
    looked up at every offset of the ball; queries outside the box are never near.
    """
    if not len(ref) or not len(query):
        return np.zeros(len(query), bool)
    lo = ref.min(0).astype(np.int64) - radius
    ext = ref.max(0).astype(np.int64) - lo + radius + 1
    size = ext + 2 * radius  # room for the offsets
    strides = np.array([size[1] * size[2], size[2], 1], np.int64)
    flat = np.zeros(int(np.prod(size)), bool)
    flat[(ref.astype(np.int64) - lo + radius) @ strides] = True
    q = query.astype(np.int64) - lo
    inside = np.all((q >= 0) & (q < ext), axis=1)
    hit = np.zeros(len(query), bool)
    if not inside.any():
        return hit
    qi = (q[inside] + radius) @ strides
    r = np.arange(-radius, radius + 1)
    off = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
    off = off[np.sum(off**2, 1) <= radius**2 + 1e-9]
    found = np.zeros(len(qi), bool)
    for o in off @ strides:
        found |= flat[qi + o]
    hit[inside] = found
    return hit


def _largest_group(index: np.ndarray, min_share: float = 1.0,
                   reach: np.ndarray | None = None) -> np.ndarray:
    """Mask of the largest 26-connected group of voxel indices, and of every other group
    holding at least ``min_share`` of its voxels (1: the largest alone), or, given ``reach``
    (per voxel, e.g. its distance from the body), reaching as far as the largest does."""
    if len(index) < 2:
        return np.ones(len(index), bool)
    lo = index.min(0)
    ext = index.max(0) - lo + 1
    grid = np.zeros(ext, bool)
    local = index - lo
    grid[tuple(local.T)] = True
    labels, n = ndimage.label(grid, structure=np.ones((3, 3, 3)))
    if n <= 1:
        return np.ones(len(index), bool)
    lab = labels[tuple(local.T)]
    sizes = np.bincount(lab)
    sizes[0] = 0
    keep = sizes >= min(min_share, 1.0) * sizes.max()
    if reach is not None:
        far = np.zeros(len(sizes))
        np.maximum.at(far, lab, reach)
        keep |= far >= far[np.argmax(sizes)]
    keep[np.argmax(sizes)] = True
    return keep[lab]


def _wing(points: np.ndarray, centroid: np.ndarray, *, tip_fraction: float,
          min_count: int, keep_points: bool, hull_chord: bool = True) -> WingPart:
    n = len(points)
    if n < min_count:
        return WingPart.missing(n)
    d = points - centroid
    r = np.linalg.norm(d, axis=1)
    k = max(3, round(tip_fraction * n))
    far = np.argpartition(r, n - k)[n - k:]
    tip = points[far].mean(0)
    mean = points.mean(0)
    q = points - mean
    _w, v = np.linalg.eigh(q.T @ q)
    axis = v[:, 2]
    if np.dot(tip - mean, axis) < 0:
        axis = -axis
    t = q @ axis
    near = np.argpartition(t, k)[:k]
    root = points[near].mean(0)
    chord = _chord(points, root, _unit(tip - root)) if hull_chord else NAN3
    return WingPart(n, tip, axis, root, chord, points if keep_points else None)


def _chord(points: np.ndarray, root: np.ndarray, span: np.ndarray, slices: int = 4,
           band=(0.35, 0.85)) -> np.ndarray:
    """Chord direction (unit, sign arbitrary): the longest pair of voxels across the span.

    In slices across the span over the outer part of the wing, the farthest pair of voxels
    (in the plane normal to the span) spans the chord: a hull of a thin wing is puffed up in
    thickness, but its extreme points are the leading and trailing edges. Slice directions are
    averaged as axes (doubled angles), weighted by their lengths.
    """
    q = points - root
    t = q @ span
    lo, hi = t.min(), t.max()
    edges = lo + (hi - lo) * np.linspace(band[0], band[1], slices + 1)
    acc = np.zeros((3, 3))
    for a, b in itertools.pairwise(edges):
        sel = (t >= a) & (t < b)
        if sel.sum() < 3:
            continue
        p = q[sel] - np.outer(t[sel], span)
        if len(p) > 400:
            p = p[:: len(p) // 400 + 1]
        d2 = np.sum((p[:, None] - p[None]) ** 2, -1)
        i, j = np.unravel_index(np.argmax(d2), d2.shape)
        v = p[i] - p[j]
        acc += np.outer(v, v)
    if not acc.any():
        return NAN3.copy()
    _w, vec = np.linalg.eigh(acc)
    c = vec[:, 2]
    return _unit(c - np.dot(c, span) * span)


def silhouette_axis(projections: np.ndarray, silhouettes, support: np.ndarray | None = None,
                    voxel_mm: float = 0.0) -> np.ndarray:
    """Long body axis (unit, sign arbitrary) from the principal axes of 2D body silhouettes.

    Each camera's silhouette axis (the line through its centroid along its major axis)
    back-projects to a plane that holds the 3D axis; the axis is the direction closest to all
    planes, each weighted by its silhouette's elongation (a view along the axis says nothing).
    Unlike the principal axis of the voxel hull, this is not biased by the hull's excess
    volume, which depends on how the body sits relative to the cameras.

    Parameters
    ----------
    projections : numpy.ndarray, shape (n_cams, 3, 4)
    silhouettes : sequence of hullrec.segment.Silhouettes
        Their ``body`` masks are used.
    support : numpy.ndarray, shape (N, 3), optional
        The body's voxel centres (lab frame, mm; the hull's voxels whose centres project
        into every view's body mask as carved, :attr:`hullrec.carve.Hull.body`). Each mask
        is then kept to the pixels within a voxel's reach of their projections
        (:func:`supported_mask`): what one view alone takes for body, such as two wings
        overlapping along its line of sight (together as dark as the body, and as wide), is
        not in the others' and does not turn that view's axis. Empty or None: the masks as
        they are.
    voxel_mm : float
        The voxels' size (mm); needed (positive) with a non-empty ``support``.

    Returns
    -------
    numpy.ndarray, shape (3,)
        NaN when fewer than two views have an elongated silhouette.
    """
    supported = support is not None and len(support) > 0
    if supported and not voxel_mm > 0:
        raise ValueError(f"silhouette_axis: a support needs the voxel size, got {voxel_mm}")
    rows = []
    for p, sil in zip(projections, silhouettes, strict=True):
        m, (r0, c0) = sil.crop("body")
        if supported:
            m = m & supported_mask(p, m.shape, (r0, c0), support, voxel_mm)
        mo = cv2.moments(m, binaryImage=True)
        if mo["m00"] < 10:
            continue
        cx, cy = c0 + mo["m10"] / mo["m00"], r0 + mo["m01"] / mo["m00"]
        cov = np.array([[mo["mu20"], mo["mu11"]], [mo["mu11"], mo["mu02"]]]) / mo["m00"]
        w, v = np.linalg.eigh(cov)
        rows.append(_plane_of_line(p, (cx, cy), v[:, 1]) * (w[1] - w[0]) / (w[1] + w[0]))
    rows = np.array(rows)
    if len(rows) < 2 or np.sum(np.linalg.norm(rows, axis=1) > 0.05) < 2:
        return NAN3.copy()
    return np.linalg.svd(rows)[2][-1]


def supported_mask(p: np.ndarray, shape: tuple[int, int], offset: tuple[int, int],
                   points: np.ndarray, voxel_mm: float) -> np.ndarray:
    """The pixels of a window within a voxel's reach of the projections of ``points``.

    Parameters
    ----------
    p : numpy.ndarray, shape (3, 4)
        The camera (lab frame, mm, to OpenCV pixels).
    shape : (int, int)
        The window's (rows, columns).
    offset : (int, int)
        Its first (row, column) in the image.
    points : numpy.ndarray, shape (N, 3)
        Voxel centres (lab frame, mm), N ≥ 1.
    voxel_mm : float
        Their size: each marks the pixels within its half diagonal (at the image scale at
        the points' centre, :func:`hullrec.carve.pixels_per_mm`), plus 1.5 px of rounding,
        of its rounded projection, also when that projection falls just outside the window.

    Returns
    -------
    numpy.ndarray of uint8 0/1, shape ``shape``
    """
    reach = voxel_mm * np.sqrt(3) / 2 * pixels_per_mm(p, points.mean(0)) + 1.5
    r = int(np.floor(reach))
    # marked on the window grown by the reach on every side, dilated, then cropped
    u, v = _project(p, points)
    col, row = u[0] - offset[1] + r, v[0] - offset[0] + r
    out = np.zeros((shape[0] + 2 * r, shape[1] + 2 * r), np.uint8)
    ok = (row >= 0) & (row < out.shape[0]) & (col >= 0) & (col < out.shape[1])
    out[row[ok], col[ok]] = 1
    disk = (np.hypot(*np.mgrid[-r:r + 1, -r:r + 1]) <= reach).astype(np.uint8)
    return cv2.dilate(out, disk)[r:r + shape[0], r:r + shape[1]]


def _plane_of_line(p: np.ndarray, centre, direction) -> np.ndarray:
    """Unit normal of the plane through a camera centre and an image line."""
    cx, cy = centre
    line = np.cross([cx, cy, 1.0], [cx + direction[0], cy + direction[1], 1.0])
    plane = p.T @ line
    return plane[:3] / np.linalg.norm(plane[:3])


def silhouette_pin(projections: np.ndarray, silhouettes, *, margin_px: int = 3,
                   min_px: int = 12) -> np.ndarray:
    """Direction of the pin (unit, sign arbitrary) from its 2D images.

    In each camera the pin is the part of the dark silhouette outside the (dilated) body
    silhouette; its principal line back-projects to a plane holding the 3D pin, and the pin's
    direction is the one closest to all planes (weighted by the visible length). A hull of a
    0.15 mm pin is a few voxels thick and its excess volume is lopsided; the 2D lines are
    sharp, and their directions are all that the roll needs.

    Returns
    -------
    numpy.ndarray, shape (3,)
        NaN when fewer than two cameras see the pin clear of the body.
    """
    rows = []
    for p, sil in zip(projections, silhouettes, strict=True):
        pts = pin_pixels(sil, margin_px)
        if len(pts) < min_px:
            continue
        m = pts.mean(0)
        q = pts - m
        ev, evec = np.linalg.eigh(q.T @ q / len(q))
        length = np.sqrt(12 * ev[1])  # a uniform segment of length L has variance L²/12
        if ev[1] < 4 * ev[0] + 1e-9:  # a blob, not a line
            continue
        rows.append(_plane_of_line(p, m, evec[:, 1]) * length)
    if len(rows) < 2:
        return NAN3.copy()
    return np.linalg.svd(np.array(rows))[2][-1]


def symmetry_normal(points: np.ndarray, axis: np.ndarray, *, max_points: int = 400,
                    cap_mm: float = 0.3) -> np.ndarray:
    """Normal of the plane through ``axis`` about which ``points`` are most nearly symmetric.

    A fly is bilaterally symmetric: its two wings are (nearly) mirror images through the
    sagittal plane, whatever the fly's shape, planform or pin. Each candidate plane (through
    the origin, containing the axis) reflects the points, and its cost is the mean distance
    of the reflected points to the nearest original point (capped at ``cap_mm``, so that an
    unmatched part counts the same wherever it is); 6° steps over 180°, then 0.5° steps
    around the best. A point within a tenth of the wings' reach from the axis (98th
    percentile) of a candidate plane counts as partly unmatched, fully so in the plane: it
    is its own mirror image whatever the plane, and two flat wings lying near one plane
    through the axis (swept back together, a few frames of every stroke) would otherwise
    make that plane, 90° from the sagittal one, the best.

    Parameters
    ----------
    points : numpy.ndarray, shape (n, 3)
        Wing voxel centres relative to the body centroid (mm).
    axis : numpy.ndarray, shape (3,)
        Unit long axis.

    Returns
    -------
    numpy.ndarray, shape (3,)
        Unit normal (sign arbitrary); NaN for fewer than 10 points.
    """
    if len(points) < 10 or not np.isfinite(axis).all():
        return NAN3.copy()
    e1 = np.cross(axis, [0.0, 0.0, 1.0])
    if np.linalg.norm(e1) < 0.1:
        e1 = np.cross(axis, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    tree = cKDTree(points)
    sub = points[:: max(1, len(points) // max_points)]
    # a point (nearly) in a candidate plane is no evidence for it: it counts as matched in
    # proportion to its distance from the plane, up to a tenth of the wings' reach
    radial = np.linalg.norm(sub - np.outer(sub @ axis, axis), axis=1)
    near = max(0.1 * float(np.percentile(radial, 98)), 1e-9)

    def cost(psi: np.ndarray) -> np.ndarray:
        n = np.cos(psi)[:, None] * e1 + np.sin(psi)[:, None] * e2        # (k, 3)
        h = sub @ n.T                                                      # (m, k)
        mirrored = sub[None] - 2 * h.T[:, :, None] * n[:, None]            # (k, m, 3)
        d, _ = tree.query(mirrored.reshape(-1, 3), distance_upper_bound=cap_mm)
        w = np.minimum(np.abs(h.T) / near, 1.0)                            # (k, m)
        d = np.minimum(d, cap_mm).reshape(len(psi), -1)
        return (w * d + (1.0 - w) * cap_mm).mean(axis=1)

    coarse = np.radians(np.arange(0.0, 180.0, 6.0))
    best = coarse[int(np.argmin(cost(coarse)))]
    fine = best + np.radians(np.arange(-6.0, 6.25, 0.5))
    psi = fine[int(np.argmin(cost(fine)))]
    return np.cos(psi) * e1 + np.sin(psi) * e2


def elongation(points: np.ndarray) -> float:
    """Ratio of the largest to the second principal spread (standard deviation) of a point
    cloud ``(n, 3)``: 1 for a ball, large for a rod."""
    q = points - points.mean(0)
    w = np.linalg.eigvalsh(q.T @ q)
    return float(np.sqrt(w[2] / w[1])) if w[1] > 0 else float("inf")


def measure_parts(hull: Hull, *, axis: np.ndarray | None = None,
                  pin_direction: np.ndarray | None = None, use_pin: bool = True,
                  symmetry: bool = False, near_voxels: int = 2,
                  min_body_voxels: int = 50,
                  min_pin_voxels: int = 12, min_wing_voxels: int = 30,
                  min_pin_elongation: float = 3.0,
                  tip_fraction: float = 0.03, keep_points: bool = False,
                  hull_chord: bool = True, frame: np.ndarray | None = None) -> FrameParts:
    """Body, pin and wings of one hull (see the module notes).

    Parameters
    ----------
    hull : Hull
    axis : numpy.ndarray, shape (3,), optional
        Long body axis measured otherwise (e.g. :func:`silhouette_axis`); default the
        principal axis of the body voxels.
    pin_direction : numpy.ndarray, shape (3,), optional
        The pin's direction measured otherwise (:func:`silhouette_pin`); default the direction
        from the body centroid to the pin voxels. The pin voxels still give its dorsal sign.
    use_pin : bool
        Take the roll from the pin when one is found (False when the movie's "pin" turned out
        not to lie in the plane of symmetry: a leg, a tether).
    symmetry : bool
        Find the wings' plane of symmetry even when the pin gives the roll (to check the
        pin, :func:`hullrec.reconstruct.check_pin`); otherwise only when it is needed.
    near_voxels : int
        Voxels within this distance of the body (or pin) belong to neither wing.
    min_body_voxels, min_pin_voxels, min_wing_voxels : int
        Below these counts a part is not measured.
    min_pin_elongation : float
        A pin is a rod: the dark group off the body is the pin only when its longest
        principal spread is at least this many times the next one (a rod ``L`` long and
        ``w`` thick gives about ``1.15 L / w``; a head cut off at its neck, or a blob, about
        1-2). A compact group is still kept out of the wings.
    tip_fraction : float
        Fraction of a wing's voxels, the farthest from the body centroid, averaged for the tip.
    keep_points : bool
        Keep each wing's voxel centres (for hull export and debugging).
    hull_chord : bool
        Estimate each wing's chord from its voxels (skip it when the chord is fitted to the
        silhouettes instead, :mod:`hullrec.wingfit`).
    frame : numpy.ndarray, shape (3, 3), optional
        The body frame known otherwise (columns ``x_b``, ``y_b``, ``z_b``, lab; signed): its
        axis, sagittal normal and dorsal side are taken as they are, and the wings split by
        its sagittal plane (a frame read again in the body frame of the frames around it,
        :func:`hullrec.track.direction_outliers`).
    """
    body = hull.body
    if body.sum() < min_body_voxels:
        return FrameParts.missing()
    bidx = hull.index[body]
    # the body's large groups: a head on a thin neck may be carved apart from the thorax
    grp = _largest_group(bidx, min_share=0.05)
    bpts = hull.points[body][grp]
    bidx = bidx[grp]
    centroid = bpts.mean(0)
    q = bpts - centroid
    if frame is not None:
        axis = frame[:, 0]
    elif axis is None or not np.isfinite(axis).all():
        _, v = np.linalg.eigh(q.T @ q)
        axis = v[:, 2]

    rest = ~body
    near_body = np.zeros(len(hull), bool)
    near_body[rest] = _near(hull.index[rest], bidx, hull.shape, near_voxels)
    pin_sel = np.flatnonzero(hull.dark & rest & ~near_body)
    if len(pin_sel) >= min_pin_voxels:
        pin_sel = pin_sel[_largest_group(hull.index[pin_sel])]
    pin_pts, pin_idx = hull.points[pin_sel], hull.index[pin_sel]
    dark_group = len(pin_pts) >= min_pin_voxels
    pin_found = dark_group and elongation(pin_pts) >= min_pin_elongation
    # wing voxels seen against the body in every view are dark too: only the largest dark
    # group (the pin, or a compact dark piece that is no wing either) is left out
    wing_sel = rest & ~near_body
    if dark_group:
        wing_sel[pin_sel] = False
        wing_sel &= ~_near(hull.index, pin_idx, hull.shape, near_voxels)
    wpts = hull.points[wing_sel]
    d = wpts - centroid
    d_perp = d - np.outer(d @ axis, axis)
    needed = (symmetry or not (pin_found and use_pin)) and frame is None
    sym = symmetry_normal(d, axis) if needed and len(wpts) >= 2 * min_wing_voxels \
        else NAN3.copy()

    if frame is not None:
        normal, dorsal = frame[:, 1], frame[:, 2]
    elif pin_found and use_pin:
        p = pin_pts.mean(0) - centroid
        dorsal = _unit(p - np.dot(p, axis) * axis)
        if pin_direction is not None and np.isfinite(pin_direction).all():
            e = pin_direction - np.dot(pin_direction, axis) * axis
            if np.linalg.norm(e) > 0.5:  # the pin is well away from the body axis
                e = _unit(e)
                dorsal = e if np.dot(e, dorsal) > 0 else -e
        normal = _unit(np.cross(dorsal, axis))
    elif np.isfinite(sym).all():
        normal = sym
        dorsal = _unit(np.cross(axis, normal))
    elif len(wpts) >= 2 * min_wing_voxels:
        # the wings spread to both sides: lateral = principal direction across the axis
        _, v2 = np.linalg.eigh(d_perp.T @ d_perp)
        normal = v2[:, 2]
        dorsal = _unit(np.cross(axis, normal))
    else:
        return FrameParts(centroid, axis, NAN3, NAN3, False, len(bpts), 0,
                          WingPart.missing(len(wpts)), WingPart.missing(0))

    widx = hull.index[wing_sel]
    dist = np.linalg.norm(d, axis=1)

    def split(normal):
        side = d @ normal
        out = []
        for sel in (side > 0, side <= 0):
            # the wing is one connected piece: its largest, with any other holding at least
            # 30 % as many voxels or reaching farther from the body (a wing cut in two by a
            # view that sees it edge-on: the outer piece holds the tip); a leg apart from it,
            # smaller and nearer the body, is left out
            sel = np.flatnonzero(sel)
            sel = sel[_largest_group(widx[sel], min_share=0.3, reach=dist[sel])]
            out.append(_wing(wpts[sel], centroid, tip_fraction=tip_fraction,
                             min_count=min_wing_voxels, keep_points=keep_points,
                             hull_chord=hull_chord))
        return out

    parts = split(normal)
    if not (pin_found and use_pin) and frame is None:
        # hinges are dorsal: the wing roots decide the dorsal sign (over time, the movie's
        # frames vote together: hullrec.track)
        roots = [w.root for w in parts if np.isfinite(w.root).all()]
        if roots and np.mean([np.dot(r - centroid, dorsal) for r in roots]) < 0:
            dorsal = -dorsal
    return FrameParts(centroid, axis, normal, dorsal, pin_found and use_pin, len(bpts),
                      len(pin_pts), parts[0], parts[1], symmetry_normal=sym)
