"""Settings of the reconstruction, as one frozen dataclass (loaded from TOML by the pipeline)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

__all__ = ["ReconstructionConfig"]

#: Settings for which 0 is meaningful (it turns a feature off or a limit away).
_ZERO_ALLOWED = frozenset({"near_voxels", "min_wing_fraction", "min_wing_score",
                           "max_gap_frames", "span_shift_mm", "wing_hint_deg",
                           "hampel_sigmas", "body_median_ms"})


@dataclass(frozen=True)
class ReconstructionConfig:
    """Reconstruction settings; defaults follow the lab's pipeline (docs/reference.md).

    Attributes
    ----------
    voxel_mm : float
        Final voxel size (50 µm, as in the paper).
    cube_half_mm : float
        Half-side of the carved cube around the fly (must reach the wing tips and pin tip).
    levels : int
        Levels of the coarse-to-fine carve.
    background_frames : int
        Frames sampled through the movie for the background and the contrast levels.
    background_percentile : float
    full_fraction : float
        Full-silhouette threshold as a fraction of the wing contrast.
    pin_open_mm : float
        Features thinner than this are opened out of the body silhouette (the pin is 0.15 mm).
    near_voxels : int
        Voxels within this distance of the body or pin belong to no wing.
    tip_fraction : float
        Farthest fraction of a wing's voxels averaged into its tip.
    min_wing_fraction : float
        A wing with fewer voxels than this fraction of its movie median is not measured (a
        wing the hull has all but lost).
    min_span_fraction : float
        Nor is a wing whose tip is nearer its hinge than this fraction of the median span (a
        wing seen edge-on by a camera vanishes from that silhouette, and from the hull).
    min_wing_score : float
        Nor is a wing whose best-fitting model (hinge to tip, turned about the span) matches
        the silhouettes worse than this fraction of the movie's median fit score (a tip found
        off the wing). The fit, not the voxel count, is the main test: a wing edge-on to one
        camera is thin there and has few voxels, yet its tip and rotation are well measured.
    chord_ratio : float
        Maximum chord over span of the wing model used to fit the wing's rotation to the
        silhouettes (Drosophila: 0.7 / 2.5 mm): the starting value of the movie's own,
        which is measured from its silhouettes (:func:`hullrec.reconstruct.fit_planform`,
        recorded in ``reconstruction.json`` ``wing_planform``).
    leading_edge_fraction : float
        Share of the chord ahead of the span axis in that model: likewise a starting value.
    tip_extension : float
        The model wing reaches this factor times the hinge-to-hull-tip distance (the hull's tip,
        the mean of its farthest voxels, falls short of the wing's end): the starting value of
        the movie's own, measured with the planform (``reconstruction.json``
        ``wing_planform``).
    span_shift_mm : float
        The span's direction (hinge to tip) is refined on the silhouettes, the tip moving at
        most this far from the hull's (0: the hull's tip is kept).
    wing_hint_deg : float
        A wing whose fitted span lies more than this (degrees) from the span the previous two
        frames predict is fitted again from the predicted one, and the better fit kept (the
        hull's tip can be far off, at the stroke's reversals; 0: off).
    hinge_frames : int
        Sampled frames used to locate the wing hinges.
    hinge_sweep_deg : float
        Step of the rotation sweep while scoring candidate hinges.
    continuity_weight, jump_weight, curvature_weight : float
        When two wing rotations fit the silhouettes, the series is chosen for smoothness
        (:func:`hullrec.track.choose_by_continuity`): path cost (radians) worth one unit of
        fit score, and the weights of the series' first and second differences.
    leading_edge_weight : float
        Cost (radians of jump) of a wing rotation whose leading edge trails the stroke in
        mid-stroke (0 turns this prior off, e.g. for backward-flapping insects).
    hampel_window, hampel_sigmas : int, float
        Outlier rejection (frames each side, threshold in robust SDs).
    max_gap_frames : int
        Gaps up to this long are interpolated (and flagged); longer ones stay NaN, except
        the dorsal side of frames whose axis and position were measured: up to
        ``fps / (2 roll_cutoff_hz) - 1`` frames (:func:`hullrec.track.lowpass_gap`).
    body_median_ms : float
        Window of the running median of body position and long axis before their low-pass
        (:func:`hullrec.track.running_median`; 0: none). Something that joins the body's
        silhouettes for less than half of it at a time (two translucent wings overlapping
        beside the body at a stroke reversal are as dark as the body) is rejected; the body's
        own motion, slower than a wingbeat (4-5 ms at 200-250 Hz), passes (1.5 ms: 6 frames
        each side at 8 kHz).
    body_cutoff_hz, roll_cutoff_hz : float
        Zero-phase low-pass cut-offs of body position and angles, and of roll.
    wing_window_ms : float
        Savitzky-Golay window (zero phase) of the wing angles.
    wing_polyorder : int
    """

    voxel_mm: float = 0.05
    cube_half_mm: float = 3.6
    levels: int = 5
    background_frames: int = 48
    background_percentile: float = 90.0
    full_fraction: float = 0.5
    pin_open_mm: float = 0.3
    near_voxels: int = 2
    tip_fraction: float = 0.03
    min_wing_fraction: float = 0.1
    min_span_fraction: float = 0.85
    min_wing_score: float = 0.75
    chord_ratio: float = 0.28
    tip_extension: float = 1.08
    leading_edge_fraction: float = 0.4
    span_shift_mm: float = 0.2
    wing_hint_deg: float = 4.0
    hinge_frames: int = 32
    hinge_sweep_deg: float = 10.0
    continuity_weight: float = 10.0
    jump_weight: float = 0.3
    curvature_weight: float = 2.0
    leading_edge_weight: float = 1.0
    hampel_window: int = 7
    hampel_sigmas: float = 4.0
    max_gap_frames: int = 8
    body_median_ms: float = 1.5
    body_cutoff_hz: float = 400.0
    roll_cutoff_hz: float = 200.0
    wing_window_ms: float = 0.7
    wing_polyorder: int = 2

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ValueError(f"{f.name} must be a number, got {v!r}")
            if not math.isfinite(v):
                raise ValueError(f"{f.name} must be a finite number, got {v!r}")
            if f.type == "int" and v != int(v):
                raise ValueError(f"{f.name} must be an integer, got {v!r}")
            zero_ok = f.name in _ZERO_ALLOWED
            if v < 0 or (v == 0 and not zero_ok):
                raise ValueError(f"{f.name} must be {'≥ 0' if zero_ok else 'positive'}, "
                                 f"got {v!r}")
        if self.levels < 1 or self.levels > 8:
            raise ValueError(f"levels must be 1..8, got {self.levels}")
        if not 50 <= self.background_percentile < 100:
            raise ValueError("background_percentile must be in [50, 100)")

    def to_dict(self) -> dict:
        return asdict(self)
