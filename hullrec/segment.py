"""Silhouettes of a backlit fly: background model, thresholds, per-frame masks.

The fly is dark on a bright background; its wings are translucent (lighter than the body).
Everything is relative to the background of each pixel, so vignetting, gradients, dust and the
camera's bit depth do not matter:

- **background**: the bright side of each pixel's history (a high percentile over frames
  spread through the movie; the fly is in view in every frame but moves). Pixels the fly
  covers in every sampled frame (a hovering body) are filled by a grey-level closing of the
  background, which leaves smooth illumination (convex upper level sets) unchanged.
- **contrast** ``c = 1 - I / (g B)``, with ``g`` a per-frame gain (flicker of the lights).
- **levels**: the fly's pixels fall in two classes, wings and body (Otsu), each level a peak
  of the contrast histogram (a peak of a thin part darker than the body, a pin, is not the
  body's: :func:`_body_level`); the *full* silhouette keeps pixels above half the wing
  contrast (an unbiased edge for the wings), the *dark* silhouette pixels above the midpoint
  of the contrast of two overlapping wings and that of the body (body and pin without the
  translucent wings, even where wings overlap),
  and the *body* silhouette is the dark one opened by a disk wider than the pin, so that the
  pin is not part of the body. What the opening removed and is not thin (a small head on a
  narrow neck, a rounded abdomen tip: a piece about as wide as it is long) is put back, so
  that the disk's size, fixed in millimetres, does not decide how much of a small fly's body
  is body.

Images are 2D arrays, ``(height, width)``, row 0 at the top.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

__all__ = [
    "BackgroundError",
    "Segmenter",
    "Silhouettes",
    "body_rim",
    "dark_background",
    "estimate_background",
    "fit_segmenter",
    "levels_segmenter",
    "pin_pixels",
    "pool_wing_levels",
    "remove_legs",
    "restore_compact",
    "segment",
    "thin_parts",
]


class BackgroundError(ValueError):
    """No fly could be found in a camera's frames."""


def _disk(diameter: int) -> np.ndarray:
    d = max(1, int(diameter)) | 1
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (d, d))


def estimate_background(frames: np.ndarray, percentile: float = 90.0) -> np.ndarray:
    """Background of a backlit movie from frames spread through it.

    Parameters
    ----------
    frames : numpy.ndarray, shape (K, H, W)
        Sampled frames (any integer or float type); K ≥ 3, better 30 or more.
    percentile : float
        The bright side of each pixel's history.

    Returns
    -------
    numpy.ndarray, shape (H, W), float32
        Background intensity, in the frames' units.
    """
    frames = np.asarray(frames)
    if frames.ndim != 3 or frames.shape[0] < 3:
        raise ValueError("need at least 3 frames of shape (H, W)")
    bright = np.percentile(frames, percentile, axis=0).astype(np.float32)
    h, w = bright.shape
    # Smooth illumination survives a flat closing; the always-covered fly does not.
    # (at a quarter of the resolution: the closing is smooth, and a large disk is slow)
    k = 4 if min(h, w) >= 128 else 1
    small = cv2.resize(bright, (w // k, h // k), interpolation=cv2.INTER_AREA) if k > 1 \
        else bright
    closed = cv2.morphologyEx(small, cv2.MORPH_CLOSE, _disk(max(5, min(h, w) // (4 * k))))
    if k > 1:
        closed = np.maximum(cv2.resize(closed, (w, h), interpolation=cv2.INTER_LINEAR), bright)
    dark_always = (bright < 0.85 * closed).astype(np.uint8)
    if dark_always.any():
        # Fill only what the fly may be: as dark as its body (measured where it moved) or
        # never still, next to where it moved, and clear of the image border (the fly
        # touching a border is not measured anyway). Static clutter stays in the
        # background: faint dust and scratches, and a tether or the dark rim of the field,
        # which reach the border.
        low = np.percentile(frames, 100 - percentile, axis=0).astype(np.float32)
        sigma = _temporal_noise(frames)
        # the fly was here at times: clearly darker in some frames than in others (beyond the
        # noise, which dominates where the background itself is nearly black)
        moving = (low < 0.85 * bright) & (bright - low > 8 * sigma)
        # covered in every frame and never still (wings and body passing over each other):
        # no plateau of frames at the bright value, as clutter has in the frames where the
        # fly is elsewhere
        plateau = np.mean(np.abs(frames - bright) <= 3 * sigma, axis=0) >= 0.1
        moving_any = ~plateau & (dark_always > 0)
        if moving.any():
            body_level = float(np.percentile(1 - low[moving] / closed[moving], 90))
            near = cv2.dilate(moving.astype(np.uint8), _disk(5)) > 0
            n, labels = cv2.connectedComponents(dark_always, connectivity=8)
            count = np.maximum(np.bincount(labels.ravel(), minlength=n), 1)
            mean = np.bincount(labels.ravel(), (1 - bright / closed).ravel(), n) / count
            fill = np.zeros(n, bool)
            fill[np.unique(labels[near & (labels > 0)])] = True
            border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0],
                                               labels[:, -1]]))
            fill[border] = False
            # as dark as the body, or always covered but never still (the fly, not clutter)
            varies = np.bincount(labels.ravel(), moving_any.ravel().astype(float), n) / count
            fill &= (mean >= 0.5 * body_level) | (varies >= 0.5)
            fill[0] = False
            bright = np.where(fill[labels], closed, bright).astype(np.float32)
    return bright


def _temporal_noise(frames: np.ndarray) -> float:
    """Robust SD (DN) of the sensor noise, from differences of successive sampled frames."""
    d = np.diff(np.asarray(frames[:, ::3, ::3], np.float32), axis=0).ravel()
    return max(1.4826 * float(np.median(np.abs(d))) / np.sqrt(2), 0.3)


@dataclass(frozen=True, eq=False)
class Segmenter:
    """Per-camera segmentation model, fitted once per movie by :func:`fit_segmenter`.

    Attributes
    ----------
    background : numpy.ndarray, shape (H, W), float32
    full_contrast, dark_contrast : float
        Contrast thresholds (fraction of the background) of the full and dark silhouettes.
    wing_contrast, body_contrast, noise : float
        Typical contrast of wings and body, and the noise (SD of the contrast) in the
        background.
    open_px : int
        Diameter of the disk that opens the dark silhouette into the body silhouette.
    floor : float
        The lowest contrast told from noise (the thresholds never go below it).
    unknown : numpy.ndarray, shape (H, W), uint8, optional
        Pixels whose background is too dark to see the fly against (a tether, the dark rim of
        the field, dirt): never part of a silhouette, and no evidence against the fly either
        (:meth:`Silhouettes.carving`).
    """

    background: np.ndarray
    full_contrast: float
    dark_contrast: float
    wing_contrast: float
    body_contrast: float
    noise: float
    open_px: int
    unknown: np.ndarray | None = None
    floor: float = 0.04
    _full: np.ndarray = None
    _dark: np.ndarray = None
    _edge: np.ndarray = None
    _gain_idx: np.ndarray = None

    def __post_init__(self):
        b = self.background.astype(np.float32)
        full = b * np.float32(1 - self.full_contrast)
        dark = b * np.float32(1 - self.dark_contrast)
        # the body's outline: half its contrast (a blurred or partly covered pixel there is
        # half body, half background)
        edge = b * np.float32(1 - max(0.5 * self.body_contrast, self.full_contrast))
        if self.unknown is not None and self.unknown.any():
            for m in (full, dark, edge):
                m[self.unknown > 0] = -1.0  # no intensity is below: never fly
        object.__setattr__(self, "_full", full)
        object.__setattr__(self, "_dark", dark)
        object.__setattr__(self, "_edge", edge)
        h, w = b.shape
        step = max(1, min(h, w) // 64)
        object.__setattr__(self, "_gain_idx", (slice(step // 2, None, step),) * 2)

    @property
    def shape(self) -> tuple[int, int]:
        return self.background.shape

    def gain(self, frame: np.ndarray) -> float:
        """Brightness of a frame relative to the background (median over a sparse grid)."""
        i = self._gain_idx
        r = frame[i].astype(np.float32) / np.maximum(self.background[i], 1e-6)
        return float(np.median(r))

    def to_dict(self) -> dict:
        return {"full_contrast": self.full_contrast, "dark_contrast": self.dark_contrast,
                "wing_contrast": self.wing_contrast, "body_contrast": self.body_contrast,
                "noise": self.noise, "open_px": self.open_px,
                "unknown_fraction": 0.0 if self.unknown is None
                else float(np.mean(self.unknown > 0))}


def fit_segmenter(frames: np.ndarray, background: np.ndarray, *, open_px: int,
                  full_fraction: float = 0.5, min_snr: float = 6.0,
                  name: str = "camera") -> Segmenter:
    """Contrast levels of wings and body from sampled frames.

    Parameters
    ----------
    frames : numpy.ndarray, shape (K, H, W)
    background : numpy.ndarray, shape (H, W)
    open_px : int
        Disk diameter (pixels) that removes the pin from the dark silhouette: about twice the
        pin's projected width, less than the body's.
    full_fraction : float
        Full-silhouette threshold as a fraction of the wing contrast (0.5: the half-coverage
        edge of a wing).
    min_snr : float
        Thresholds never go below this many noise SDs.
    name : str
        For messages.

    Raises
    ------
    BackgroundError
        No fly-like dark pixels in the frames.
    """
    frames = np.asarray(frames, dtype=np.float32)
    b = np.maximum(background.astype(np.float32), 1e-6)
    unknown = dark_background(frames, b)
    known = unknown == 0
    c = 1.0 - frames / b
    # gain per frame (flicker) before measuring the contrast
    c = 1.0 - (1.0 - c) / np.median((1.0 - c)[:, ::4, ::4], axis=(1, 2))[:, None, None]
    c = np.where(known, c, 0.0)  # too dark to measure: taken as background
    sample = c[:, ::2, ::2][:, known[::2, ::2]].ravel()
    med = float(np.median(sample))
    noise = float(1.4826 * np.median(np.abs(sample - med))) + 1e-4
    floor = max(min_snr * noise, 0.04)
    fly = c[c > floor]
    if fly.size < 20 * frames.shape[0]:
        raise BackgroundError(f"{name}: no fly in view (no pixels darker than the background "
                              f"by more than {100 * floor:.0f} %)")
    v = np.clip(fly * 255.0, 0, 255).astype(np.uint8)
    t, _ = cv2.threshold(v.reshape(-1, 1), 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    split = float(t) / 255.0
    # Each level is a peak of the contrast histogram: fully covered pixels pile up there,
    # the partly covered pixels at every edge spread below it (and would pull a median
    # down). The single wing is the lowest clear peak below the split: two wings over each
    # other make a darker one (in a side view it can be the larger).
    width = max(2 * noise, 0.02)
    wing = _peaks(fly[fly <= split], width)[0] if np.any(fly <= split) else split
    body = _body_level(c[:: max(1, len(c) // 12)], fly, split, wing, width)
    return levels_segmenter(b, wing, body, noise=noise, floor=floor, open_px=open_px,
                            full_fraction=full_fraction,
                            unknown=unknown if unknown.any() else None)


def levels_segmenter(background: np.ndarray, wing: float, body: float, *, noise: float,
                     floor: float, open_px: int, full_fraction: float = 0.5,
                     unknown: np.ndarray | None = None) -> Segmenter:
    """The segmenter of given wing and body contrasts (thresholds as :func:`fit_segmenter`)."""
    full = max(full_fraction * wing, floor)
    # two wings over each other are darker than one: keep them out of the dark silhouette
    # whenever the body is told from them (the margin is the noise's, not the floor's, which
    # has a minimum: with noisy footage that once let overlapping wings into the body)
    overlap = 1.0 - (1.0 - wing) ** 2
    dark = 0.5 * (overlap + body) if overlap < body - 4 * noise else 0.5 * (wing + body)
    dark = max(dark, full + floor)
    return Segmenter(background=background, full_contrast=full, dark_contrast=dark,
                     wing_contrast=wing, body_contrast=body, noise=noise, open_px=int(open_px),
                     unknown=unknown, floor=floor)


def pool_wing_levels(segmenters, full_fraction: float = 0.5, tolerance: float = 0.1):
    """One wing level for all cameras: a wing's contrast is its transmission, the same in
    every view. A camera whose level is more than ``tolerance`` from the median of all
    (e.g. a side view where the two wings overlap more than they show singly) takes the
    median."""
    levels = np.array([s.wing_contrast for s in segmenters])
    med = float(np.median(levels))
    return [s if abs(s.wing_contrast - med) <= tolerance else
            levels_segmenter(s.background, med, s.body_contrast, noise=s.noise, floor=s.floor,
                             open_px=s.open_px, full_fraction=full_fraction, unknown=s.unknown)
            for s in segmenters]


def _peaks(values: np.ndarray, width: float, prominence: float = 0.25) -> list[float]:
    """Peaks of a histogram of ``values``, ascending.

    Peaks are local maxima of the histogram (bins of ``width``, smoothed over three bins,
    which also evens out the comb of quantised images) at least ``prominence`` times as
    high as the tallest; each is refined by a parabola.
    """
    lo = float(values.min())
    n = max(1, int(np.ceil((float(values.max()) - lo) / width)))
    if n < 3:
        return [float(np.median(values))]
    counts, edges = np.histogram(values, bins=n, range=(lo, lo + n * width))
    smooth = np.convolve(np.pad(counts.astype(float), 2, mode="constant"),
                         [1 / 9, 2 / 9, 3 / 9, 2 / 9, 1 / 9], mode="valid")
    padded = np.pad(smooth, 1, mode="constant")
    peak = (smooth >= padded[:-2]) & (smooth >= padded[2:]) & \
        (smooth >= prominence * smooth.max())
    out = []
    for k in np.flatnonzero(peak):
        shift = 0.0
        if 0 < k < n - 1:
            a, b, c = smooth[k - 1], smooth[k], smooth[k + 1]
            denom = a - 2 * b + c
            shift = float(np.clip(0.5 * (a - c) / denom, -0.5, 0.5)) if denom < 0 else 0.0
        out.append(float(edges[k] + width * (0.5 + shift)))
    return out


def _thickness(contrast: np.ndarray, level: float) -> float:
    """Median over frames ``(K, H, W)`` of the largest inscribed radius (px) of the largest
    connected piece of the pixels with contrast above ``level`` (the fly's: what is still
    stays in the background)."""
    radii = []
    for c in contrast:
        m = (c > level).astype(np.uint8)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
        if n > 1:
            big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
            one = (labels == big).astype(np.uint8)
            radii.append(float(cv2.distanceTransform(one, cv2.DIST_L2, 3).max()))
    return float(np.median(radii)) if radii else 0.0


def _body_level(contrast: np.ndarray, fly: np.ndarray, split: float, wing: float,
                width: float, thin_ratio: float = 0.5) -> float:
    """The body's contrast: the highest clear peak above the wing/body split, unless that
    peak belongs to a thin part.

    The pin can be darker than the body (a steel pin against a slightly translucent body),
    and a thick one makes a peak of its own, above the split or with the body below it. The
    pixels above the midpoint between the highest peak and the next lower one (above the
    wing's) are then the pin alone: their largest inscribed radius is the pin's half-width,
    much less than that of the pixels of the lower peak and above (the body with its pin).
    When it is less than ``thin_ratio`` times that, the lower peak is the body's.

    Parameters
    ----------
    contrast : numpy.ndarray, shape (K, H, W)
        Contrast of sampled frames (a few are enough).
    fly : numpy.ndarray
        The fly's contrasts (all frames).
    split, wing, width : float
        The wing/body split, the wing's level and the histogram's bin width.
    """
    above = fly[fly > split]
    if not above.size:
        return split
    hi = _peaks(above, width)[-1]
    below = fly[(fly > wing + 2 * width) & (fly < hi - 2 * width)]
    if below.size < 20:
        return hi
    lo = _peaks(below, width)[-1]
    if _thickness(contrast, 0.5 * (hi + lo)) < thin_ratio * _thickness(contrast, lo - width):
        return lo
    return hi


def dark_background(frames: np.ndarray, background: np.ndarray, *, min_snr: float = 20.0,
                    grow_px: int = 2) -> np.ndarray:
    """Pixels whose background is too dark to see a fly against (uint8 mask, 1 = unknown).

    The sensor noise ``σ`` (DN) is measured from differences of successive frames (robust
    SD); a pixel is unknown when its background is below ``min_snr · σ`` (then even a
    clearly visible wing, 20 % darker, would be within 4 σ of the noise), grown by
    ``grow_px`` for the blurred edges of dark objects.

    Parameters
    ----------
    frames : numpy.ndarray, shape (K, H, W)
    background : numpy.ndarray, shape (H, W)
    """
    dark = (background < min_snr * _temporal_noise(frames)).astype(np.uint8)
    if dark.any() and grow_px > 0:
        dark = cv2.dilate(dark, _disk(2 * grow_px + 1))
    return dark


@dataclass(frozen=True, eq=False)
class Silhouettes:
    """The masks of one camera frame, ``uint8`` 0/1 arrays of shape (H, W).

    ``full``: the whole fly (body, pin, wings, legs); ``dark``: body and pin (no translucent
    wing); ``body``: the dark mask without thin parts (the pin, legs). ``roi`` ``(r0, r1, c0,
    c1)``: the window that was segmented (the masks are 0 outside it). ``pin``: pixel
    coordinates ``(k, 2)`` (x, y) of the largest thin dark part, once :func:`remove_legs` has
    looked (empty when there is none; None when not looked for yet). ``unknown``: the
    segmenter's unknown pixels (None when there are none). ``rim``: the pixels along the
    body's outline that the dark level leaves out (:func:`body_rim`; None: none): the carve
    counts them as body and dark (:meth:`carving`), the 2D measures (axis, pin, wing fits)
    keep to the masks themselves, whose rim is missing on every side alike (the self-check's
    body template, made of carved voxels, holds it).
    """

    full: np.ndarray
    dark: np.ndarray
    body: np.ndarray
    roi: tuple[int, int, int, int] | None = None
    pin: np.ndarray | None = None
    unknown: np.ndarray | None = None
    rim: np.ndarray | None = None

    def carving(self, name: str) -> np.ndarray:
        """The mask ``name`` for carving: unknown pixels (:attr:`Segmenter.unknown`) count as
        fly, since they are no evidence that a voxel is empty; the body's rim counts as
        ``dark`` and ``body``."""
        m = getattr(self, name)
        if self.rim is not None and name in ("dark", "body"):
            m = m | self.rim
        return m if self.unknown is None else m | self.unknown

    def crop(self, name: str) -> tuple[np.ndarray, tuple[int, int]]:
        """The mask ``name`` inside the segmented window, and the window's (row, col) offset."""
        m = getattr(self, name)
        if self.roi is None:
            return m, (0, 0)
        r0, r1, c0, c1 = self.roi
        return m[r0:r1, c0:c1], (r0, c0)


def _fill_holes(mask: np.ndarray) -> np.ndarray:
    h, w = mask.shape
    flood = np.zeros((h + 2, w + 2), np.uint8)
    flood[1:-1, 1:-1] = mask
    cv2.floodFill(flood, None, (0, 0), 2)
    return (flood[1:-1, 1:-1] != 2).astype(np.uint8)


def segment(frame: np.ndarray, seg: Segmenter, roi=None) -> Silhouettes:
    """Full, dark and body silhouettes of one frame, and the body's rim (:func:`body_rim`).

    Parameters
    ----------
    frame : numpy.ndarray, shape (H, W)
    seg : Segmenter
    roi : (r0, r1, c0, c1), optional
        Only this window is segmented (the rest of the masks is 0).
    """
    g = seg.gain(frame)
    if roi is None:
        roi = (0, frame.shape[0], 0, frame.shape[1])
    r0, r1, c0, c1 = roi
    win = frame[r0:r1, c0:c1].astype(np.float32)
    full = (win < g * seg._full[r0:r1, c0:c1]).astype(np.uint8)
    dark = (win < g * seg._dark[r0:r1, c0:c1]).astype(np.uint8)
    full = _fill_holes(_clean(full))
    dark = _fill_holes(dark) & full  # specks were cleaned from ``full``
    body = restore_compact(dark, cv2.morphologyEx(dark, cv2.MORPH_OPEN, _disk(seg.open_px)),
                           seg.open_px) if seg.open_px > 1 else dark
    # the body's rim (not the pin's or the legs')
    rim = body_rim(dark, full, (win < g * seg._edge[r0:r1, c0:c1]).astype(np.uint8)) & \
        cv2.dilate(body, np.ones((3, 3), np.uint8))
    out = []
    for m in (full, dark, body, rim):
        z = np.zeros(frame.shape, np.uint8)
        z[r0:r1, c0:c1] = m
        out.append(z)
    return Silhouettes(*out[:3], roi=(r0, r1, c0, c1), unknown=seg.unknown, rim=out[3])


def body_rim(dark: np.ndarray, full: np.ndarray, edge: np.ndarray) -> np.ndarray:
    """The pixels along the body's outline that the dark silhouette leaves out.

    The dark level lies near the body's own contrast (two wings over each other must stay
    below it), so the partly covered and blurred pixels along the body's outline fall short of
    it: the dark silhouette is the body less a rim, a large share of a small body's image (a
    head 8 px across loses half its area to a 1 px rim) and more of its thinner parts, which
    would shrink the body hull and move its centroid toward its thickest part. The rim is the
    pixels next to the dark silhouette and next to the background at once, at least half as
    dark as the body (``edge``): where a wing joins the body its pixels border wing, not
    background, and stay out. It is one pixel wide: where blur spreads the outline over more
    pixels, those nearer the background are left out.

    Parameters
    ----------
    dark, full, edge : numpy.ndarray of uint8 0/1, shape (H, W)
        The dark and full silhouettes, and the pixels past half the body's contrast.
    """
    k = np.ones((3, 3), np.uint8)
    return cv2.dilate(dark, k) & cv2.dilate(1 - full, k) & edge & full & (1 - dark)


def restore_compact(dark: np.ndarray, opened: np.ndarray, open_px: int,
                    max_thinness: float = 3.0) -> np.ndarray:
    """The opened dark mask with the compact pieces the opening took away put back.

    Each connected piece of ``dark`` outside ``opened`` is measured by its thinness,
    ``area / (π r²)`` with ``r`` its largest inscribed radius (distance transform of the piece):
    1 for a disk, the aspect ratio for an ellipse, ``4 L / (π w)`` for a bar ``L`` long and
    ``w`` wide. A pin or a leg is a bar several times longer than wide; a head carried on a
    narrow neck, or a rounded end the disk could not fit into, is not. Pieces with thinness
    below ``max_thinness`` and an inscribed radius of at least ``max(2, open_px / 4)`` pixels
    (not the slivers an opening shaves off every corner) that come within ``open_px / 2`` of
    the opened mask go back into the body: a head joined to the thorax by a neck too pale or
    too thin to be dark is apart from it in the dark silhouette in some views and not in
    others, and a body that lost its head in one camera's view would move its centroid back
    by a tenth of a millimetre in just those frames.

    Parameters
    ----------
    dark, opened : numpy.ndarray of uint8 0/1, shape (H, W)
        The dark silhouette and its opening.
    open_px : int
        Diameter (pixels) of the opening disk.
    max_thinness : float

    Returns
    -------
    numpy.ndarray of uint8 0/1, shape (H, W)
    """
    residue = dark & (1 - opened)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(residue, connectivity=8)
    if n <= 1:
        return opened
    dist = cv2.distanceTransform(residue, cv2.DIST_L2, 3)
    inside = np.flatnonzero(labels)
    r = np.zeros(n)
    np.maximum.at(r, labels.ravel()[inside], dist.ravel()[inside])
    area = stats[:, cv2.CC_STAT_AREA].astype(float)
    keep = (r >= max(2.0, open_px / 4)) & (area < max_thinness * np.pi * r ** 2)
    # only pieces near what the opening kept (a dark blob far from it is not body)
    # (at least the 3 × 3 square: a 3 px ellipse is a cross, which a piece touching only at
    # a corner would miss)
    reach = (np.ones((3, 3), np.uint8) if open_px // 2 <= 1 else
             _disk(2 * (open_px // 2) + 1))
    near = np.zeros(n, bool)
    near[np.unique(labels[cv2.dilate(opened, reach) > 0])] = True
    keep &= near
    keep[0] = False
    if not keep.any():
        return opened
    return opened | keep.astype(np.uint8)[labels]


def thin_parts(sil: Silhouettes, margin_px: int):
    """Connected thin dark parts (pin, legs): the dark silhouette outside the dilated body.

    Returns
    -------
    n, labels, stats : as ``cv2.connectedComponentsWithStats`` on the segmented window
    offset : (row, col) of the window in the image
    """
    d, offset = sil.crop("dark")
    b, _ = sil.crop("body")
    k = _disk(2 * margin_px + 1)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(d & (1 - cv2.dilate(b, k)),
                                                           connectivity=8)
    return n, labels, stats, offset


def pin_pixels(sil: Silhouettes, margin_px: int) -> np.ndarray:
    """Pixel coordinates ``(k, 2)`` (x, y) of the largest thin dark part (the pin), or empty.

    Taken from ``sil.pin`` when :func:`remove_legs` has found them already.
    """
    if sil.pin is not None:
        return sil.pin
    return _largest_thin_part(*thin_parts(sil, margin_px))


def _largest_thin_part(n, labels, stats, offset) -> np.ndarray:
    if n < 2:
        return np.empty((0, 2))
    j = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    x0, y0, w, h = stats[j, :4]
    ys, xs = np.nonzero(labels[y0:y0 + h, x0:x0 + w] == j)
    return np.column_stack([xs + x0 + offset[1], ys + y0 + offset[0]]).astype(float)


def remove_legs(sil: Silhouettes, margin_px: int, min_px: int = 4) -> Silhouettes:
    """Take thin dark appendages other than the pin (legs) out of the silhouettes.

    The thin dark parts are the dark silhouette outside the (dilated) body; the largest of
    them is the pin (0.15 mm thick and 1.5-2 mm long, more than any leg), the others are legs.
    Legs would otherwise join the wing voxels; they are removed, slightly dilated, from the
    full and dark silhouettes (where a leg crosses a wing the wing loses a thin slot).
    """
    n, labels, stats, (r0, c0) = found = thin_parts(sil, margin_px)
    pin = _largest_thin_part(*found)
    if n <= 2:
        return replace(sil, pin=pin)
    area = stats[1:, cv2.CC_STAT_AREA]
    legs = np.zeros(n, np.uint8)
    legs[1:] = area >= min_px
    legs[1 + int(np.argmax(area))] = 0  # the pin
    if not legs.any():
        return replace(sil, pin=pin)
    leg = cv2.dilate(legs[labels], np.ones((3, 3), np.uint8))
    full, dark = sil.full.copy(), sil.dark.copy()
    h, w = leg.shape
    full[r0:r0 + h, c0:c0 + w] &= 1 - leg
    dark[r0:r0 + h, c0:c0 + w] &= 1 - leg
    return Silhouettes(full, dark, sil.body, roi=sil.roi, pin=pin, unknown=sil.unknown,
                       rim=None if sil.rim is None else sil.rim & full)


def _clean(mask: np.ndarray) -> np.ndarray:
    """Drop specks: components much smaller than the largest one."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n <= 2:
        return mask
    area = stats[1:, cv2.CC_STAT_AREA]
    keep = np.zeros(n, np.uint8)
    keep[1:] = area >= max(4, 0.01 * area.max())
    return keep[labels]
