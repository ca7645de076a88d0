"""A family of flies, rigs and footage around the named scenarios (``hullrec generate --vary``).

One integer draws everything that a reconstruction must not assume (docs/architecture.md,
"Validating beyond our own renders"): the fly's shape (body length and the proportions and
offsets of head, thorax and abdomen; wing span, chord, planform and leading-edge share; hinge
position; legs; the pin, its length, lean and thickness, or no pin), the rig (each camera up to
10° off its orthogonal view, principal point ±30 px, focal length ±15 %, image size, image
scale 25-60 µm per pixel at the fly), the footage (background level, vignetting and gradient,
or a real background cropped and turned; transmissions, lamp flicker, noise, motion blur) and
the flight's heading, turn and roll. The draw is a frozen :class:`Variation`, recorded in
``truth.json``.

The ranges are the constants of this module (:data:`RANGES`); every draw is uniform in them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from calibration import Calibration, Camera, dlt_from_pinhole
from calibration.synthetic import LAB_VIEWS
from hullrec.morphology import Morphology

from .flymodel import FlyModel, FlyShape, Leg
from .render import Optics
from .scenarios import Scenario

__all__ = ["RANGES", "CameraDraw", "Variation", "draw_variation", "fit_background"]

#: Uniform ranges of every drawn quantity.
RANGES = {
    "body_length_mm": (2.0, 3.0),
    "part_scale": (0.75, 1.25),          # each semi-axis and each centre offset of the parts
    "wing_span_mm": (2.0, 3.0),
    "chord_over_span": (0.22, 0.36),
    "leading_edge_fraction": (0.1, 0.45),  # share of the chord ahead of the hinge-tip line
    "wing_base_exponent": (0.3, 0.8),
    "wing_tip_exponent": (0.3, 0.9),
    "hinge_x": (-0.1, 0.4),               # hinge, in thorax semi-axes from its centre
    "hinge_y": (0.55, 0.85),
    "hinge_z": (0.45, 0.85),
    "legs": (0, 6),
    "leg_length_mm": (0.6, 1.4),
    "leg_radius_mm": (0.02, 0.04),
    "pin_probability": 0.7,
    "pin_length_mm": (1.0, 2.5),
    "pin_lean_deg": (-40.0, 40.0),        # positive leans backward
    "pin_diameter_mm": (0.1, 0.25),
    "tilt_deg": (0.0, 10.0),              # each camera off its orthogonal view
    "principal_px": (-30.0, 30.0),
    "focal_px": (6000 * 0.85, 6000 * 1.15),
    "image_px": (256, 1024),
    "mm_per_px": (0.025, 0.060),
    "background": (140.0, 235.0),
    "vignetting": (0.0, 0.5),
    "gradient": (0.0, 0.12),
    "body_transmission": (0.04, 0.25),
    "pin_transmission": (0.02, 0.15),
    "wing_transmission": (0.4, 0.75),
    "read_noise": (0.5, 3.0),
    "shot_noise": (0.0, 0.04),
    "exposure_us": (0.0, 40.0),
    "flicker": (0.0, 0.04),
    "flicker_hz": (100.0, 120.0),
    "heading_deg": (0.0, 360.0),
    "yaw_rate_deg_s": (-200.0, 200.0),
    "roll_deg": (-15.0, 15.0),
    "roll_amp_deg": (0.0, 8.0),
    "roll_freq_hz": (10.0, 30.0),
}

_MAX_PX = RANGES["image_px"][1]

#: Reach of a fly around its centroid (mm): the longest wing from its hinge, or the pin.
_REACH_MM = 4.0


@dataclass(frozen=True)
class CameraDraw:
    """One drawn camera.

    Attributes
    ----------
    name : str
        ``xy``, ``xz`` or ``yz`` (the orthogonal view it is turned away from).
    tilt_rotvec : (3,)
        Rotation (radians, axis × angle) applied to the orthogonal view.
    focal_px : float
    principal_offset_px : (2,)
        Principal point from the image centre (px).
    size : (width, height)
    mm_per_px : float
        Image scale at the centre of the volume (sets the camera's distance).
    background_crop : (3,)
        For a real background: crop origin as fractions of the free room (u, v) and the number
        of quarter turns.
    """

    name: str
    tilt_rotvec: tuple[float, float, float]
    focal_px: float
    principal_offset_px: tuple[float, float]
    size: tuple[int, int]
    mm_per_px: float
    background_crop: tuple[float, float, int]

    @property
    def tilt_deg(self) -> float:
        return math.degrees(float(np.linalg.norm(self.tilt_rotvec)))

    def camera(self, field_mm: float = 0.0) -> Camera:
        """The DLT camera, its image grown (to 1024 px, then coarser pixels) to hold
        ``field_mm`` of the volume."""
        w, h = self.size
        mm_per_px = self.mm_per_px
        if field_mm > 0:
            need = 2 * math.ceil(field_mm / mm_per_px / 2)  # even sizes (video writers)
            if need > _MAX_PX:
                need, mm_per_px = _MAX_PX, field_mm / _MAX_PX
            w, h = max(w, need), max(h, need)
        r = Rotation.from_rotvec(self.tilt_rotvec).as_matrix() @ LAB_VIEWS[self.name]
        cx = (w - 1) / 2 + self.principal_offset_px[0]
        cy = (h - 1) / 2 + self.principal_offset_px[1]
        k = np.array([[self.focal_px, 0, cx], [0, self.focal_px, cy], [0, 0, 1.0]])
        c = -self.focal_px * mm_per_px * r[2]
        return Camera(self.name, dlt_from_pinhole(k, r, c), width=w, height=h)


@dataclass(frozen=True)
class Variation:
    """One draw of the family (see the module docstring); ``seed`` reproduces it."""

    seed: int
    morphology: Morphology
    shape: FlyShape
    legs: bool
    pin: bool
    cameras: tuple[CameraDraw, ...]
    optics: Optics
    heading_deg: float
    yaw_rate_deg_s: float
    roll_deg: float
    roll_amp_deg: float
    roll_freq_hz: float

    def model(self, pin: bool = True) -> FlyModel:
        """The drawn fly (``pin=False`` leaves its pin out even if the draw has one)."""
        return FlyModel(morphology=self.morphology, legs=self.legs, pin=self.pin and pin,
                        shape=self.shape)

    def rig(self, path_extent_mm: float = 0.0) -> Calibration:
        """The cameras, each image large enough for the fly's path and its reach.

        Parameters
        ----------
        path_extent_mm : float
            Largest extent of the body centroid's path (mm); the field of view is grown to
            at least this plus twice the fly's reach and the principal-point offset.
        """
        field_mm = path_extent_mm + 2 * _REACH_MM
        cams = []
        for c in self.cameras:
            off = 2 * max(abs(v) for v in c.principal_offset_px) * c.mm_per_px
            cams.append(c.camera(field_mm + off))
        return Calibration(tuple(cams))

    def scenario(self, scenario: Scenario) -> Scenario:
        """The scenario flown at the drawn heading, turn and roll (added to its own)."""
        return replace(scenario, yaw_deg=scenario.yaw_deg + self.heading_deg,
                       yaw_rate_deg_s=scenario.yaw_rate_deg_s + self.yaw_rate_deg_s,
                       roll_deg=scenario.roll_deg + self.roll_deg,
                       roll_amp_deg=max(scenario.roll_amp_deg, self.roll_amp_deg),
                       roll_freq_hz=self.roll_freq_hz if self.roll_amp_deg > scenario.roll_amp_deg
                       else scenario.roll_freq_hz)

    def to_dict(self) -> dict:
        """Plain values for ``truth.json``."""
        return {"seed": self.seed, "morphology": self.morphology.to_dict(),
                "shape": self.shape.to_dict(), "legs": self.legs, "pin": self.pin,
                "cameras": [{**asdict(c), "tilt_deg": c.tilt_deg} for c in self.cameras],
                "optics": self.optics.to_dict(), "heading_deg": self.heading_deg,
                "yaw_rate_deg_s": self.yaw_rate_deg_s, "roll_deg": self.roll_deg,
                "roll_amp_deg": self.roll_amp_deg, "roll_freq_hz": self.roll_freq_hz}


def _u(rng, key):
    lo, hi = RANGES[key]
    return float(rng.uniform(lo, hi))


def _draw_shape(rng, base: FlyShape) -> FlyShape:
    s = RANGES["part_scale"]
    parts = []
    for name, c, a in base.parts:
        c = np.asarray(c, float) * rng.uniform(*s, 3)
        a = np.asarray(a, float) * rng.uniform(*s, 3)
        c[1] = 0.0  # sagittal symmetry
        parts.append((name, tuple(c), tuple(a)))
    thorax = {n: (c, a) for n, c, a in parts}["thorax"]
    tc, ta = np.asarray(thorax[0]), np.asarray(thorax[1])
    legs = []
    n_legs = int(rng.integers(RANGES["legs"][0], RANGES["legs"][1] + 1))
    for i in sorted(rng.choice(len(base.legs), size=n_legs, replace=False)):
        leg = base.legs[i]
        root = np.asarray(leg.root, float)
        root[0] = tc[0] + (root[0] - 0.43) * ta[0] / 0.48  # under this thorax
        root[2] = tc[2] - 0.55 * ta[2]
        d = np.asarray(leg.direction, float) + rng.normal(0, 0.3, 3)
        d[2] = -abs(d[2]) - 0.3  # hanging down
        legs.append(Leg(tuple(root), tuple(d), _u(rng, "leg_length_mm"),
                        _u(rng, "leg_radius_mm")))
    exponents = (_u(rng, "wing_base_exponent"), _u(rng, "wing_tip_exponent"))
    pin_base = (tc[0] + rng.uniform(-0.3, 0.3) * ta[0], tc[2] + 0.9 * ta[2])
    return FlyShape(parts=tuple(parts), legs=tuple(legs), wing_exponents=exponents,
                    pin_base=pin_base)


def _place_hinge(rng, morphology: Morphology, shape: FlyShape) -> FlyShape:
    """The hinge on the drawn thorax, in final body coordinates."""
    model = FlyModel(morphology=morphology, shape=shape, pin=False)
    names = [n for n, _, _ in shape.parts]
    centre, axes, rot = model._ellipsoids[names.index("thorax")]
    local = axes * np.array([_u(rng, "hinge_x"), _u(rng, "hinge_y"), _u(rng, "hinge_z")])
    return replace(shape, hinge_mm=tuple(float(v) for v in centre + rot @ local))


def draw_variation(seed: int, *, base: Morphology | None = None) -> Variation:
    """Draw a fly, a rig and footage from :data:`RANGES` (the same seed, the same draw).

    Parameters
    ----------
    seed : int
    base : Morphology, optional
        Constants not drawn (mass, inertia, stroke plane, aerodynamics) come from it.
    """
    rng = np.random.default_rng([seed, 0x11])
    base = base or Morphology()
    span = _u(rng, "wing_span_mm")
    morph = replace(base, body_length_mm=_u(rng, "body_length_mm"), wing_span_mm=span,
                    wing_chord_mm=span * _u(rng, "chord_over_span"),
                    leading_edge_fraction=_u(rng, "leading_edge_fraction"),
                    pin_length_mm=_u(rng, "pin_length_mm"),
                    pin_tilt_deg=_u(rng, "pin_lean_deg"),
                    pin_diameter_mm=_u(rng, "pin_diameter_mm"))
    shape = _place_hinge(rng, morph, _draw_shape(rng, FlyShape()))
    placed = FlyModel(morphology=morph, shape=shape, pin=False)._ellipsoids
    thorax = [n for n, _, _ in shape.parts].index("thorax")
    morph = replace(morph, thorax_width_mm=float(2 * placed[thorax][1][1]))
    pin = bool(rng.uniform() < RANGES["pin_probability"])
    cams = []
    for name in LAB_VIEWS:
        axis = rng.standard_normal(3)
        axis /= np.linalg.norm(axis)
        tilt = math.radians(_u(rng, "tilt_deg")) * axis
        size = tuple(2 * int(rng.integers(RANGES["image_px"][0] // 2,
                                          RANGES["image_px"][1] // 2 + 1)) for _ in range(2))
        cams.append(CameraDraw(name=name, tilt_rotvec=tuple(float(v) for v in tilt),
                               focal_px=_u(rng, "focal_px"),
                               principal_offset_px=(_u(rng, "principal_px"),
                                                    _u(rng, "principal_px")),
                               size=size, mm_per_px=_u(rng, "mm_per_px"),
                               background_crop=(float(rng.uniform()), float(rng.uniform()),
                                                int(rng.integers(4)))))
    optics = Optics(background=_u(rng, "background"), vignetting=_u(rng, "vignetting"),
                    gradient=_u(rng, "gradient"),
                    body_transmission=_u(rng, "body_transmission"),
                    pin_transmission=_u(rng, "pin_transmission"),
                    wing_transmission=_u(rng, "wing_transmission"),
                    read_noise=_u(rng, "read_noise"), shot_noise=_u(rng, "shot_noise"),
                    exposure_us=_u(rng, "exposure_us"), flicker=_u(rng, "flicker"),
                    flicker_hz=_u(rng, "flicker_hz"))
    return Variation(seed=seed, morphology=morph, shape=shape,
                     legs=bool(shape.legs), pin=pin, cameras=tuple(cams), optics=optics,
                     heading_deg=_u(rng, "heading_deg"),
                     yaw_rate_deg_s=_u(rng, "yaw_rate_deg_s"), roll_deg=_u(rng, "roll_deg"),
                     roll_amp_deg=_u(rng, "roll_amp_deg"), roll_freq_hz=_u(rng, "roll_freq_hz"))


def fit_background(image: np.ndarray, size: tuple[int, int],
                   crop: tuple[float, float, int]) -> np.ndarray:
    """A real background turned and cropped (or enlarged) to an image size.

    Parameters
    ----------
    image : numpy.ndarray, shape (H, W)
        The background (any numeric type).
    size : (width, height)
    crop : (u, v, quarter_turns)
        Crop origin as fractions of the free room, and turns by 90°.

    Returns
    -------
    numpy.ndarray, shape (height, width), float32
    """
    img = np.rot90(np.asarray(image, np.float32), int(crop[2]))
    w, h = size
    scale = max(w / img.shape[1], h / img.shape[0], 1.0)
    if scale > 1.0:
        img = cv2.resize(img, (math.ceil(img.shape[1] * scale), math.ceil(img.shape[0] * scale)),
                         interpolation=cv2.INTER_LINEAR)
    c0 = round(crop[0] * (img.shape[1] - w))
    r0 = round(crop[1] * (img.shape[0] - h))
    return np.ascontiguousarray(img[r0:r0 + h, c0:c0 + w])
