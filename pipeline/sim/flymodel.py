"""A 3D fly for the renderer: body (head, thorax, abdomen), pin, optional legs, two wings.

Parts are trimesh meshes in local frames, posed by the 12-DOF state of docs/conventions.md:

- body parts and legs in body coordinates, relative to the body centroid (the state position:
  the centroid of head + thorax + abdomen, without wings, pin or legs);
- the pin on the notum, in the sagittal plane, leaning backward (or forward);
- each wing as a flat planform (elliptical by default, :class:`FlyShape`) in wing
  coordinates ``(r, w)``: ``r`` along the span from the hinge, ``w`` along the chord toward
  the leading edge, posed as
  ``X = hinge + r s + w c`` with ``s, c`` from :func:`hullrec.angles.wing_vectors`.

Lengths in millimetres, angles in radians.
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass, field

import numpy as np
import trimesh

from hullrec.angles import body_rotation, stroke_plane_rotation, wing_vectors
from hullrec.morphology import Morphology

__all__ = ["FlyModel", "FlyShape", "FlyState", "Leg", "PosedPart"]

# Ellipsoids for a 2.4 mm fly: (centre, semi-axes) in body coordinates before centring (mm).
# The centres are placed so that the long principal axis of the body volume is x_b (within
# 0.001°); other shapes are turned until it is (:class:`FlyShape`).
_BODY_PARTS = (
    ("head", (0.971, 0.0, -0.018), (0.22, 0.30, 0.25)),
    ("thorax", (0.43, 0.0, 0.147), (0.48, 0.39, 0.45)),
    ("abdomen", (-0.53, 0.0, 0.094), (0.68, 0.33, 0.31)),
)
_LEGS = [  # (root x, root y) on the ventral thorax, direction (x, y, z) in body coordinates
    (0.62, 0.10, (0.5, 0.5, -1.0)), (0.40, 0.12, (0.0, 0.6, -1.0)), (0.18, 0.10, (-0.6, 0.5, -1.0)),
]


@dataclass(frozen=True)
class Leg:
    """One leg: a thin cylinder from a root under the thorax.

    Attributes
    ----------
    root : (x, y, z)
        Root in the coordinates of :attr:`FlyShape.parts` (mm, before centring).
    direction : (x, y, z)
        Direction of the leg (body coordinates; normalised when posed).
    length_mm, radius_mm : float
    """

    root: tuple[float, float, float]
    direction: tuple[float, float, float]
    length_mm: float = 1.0
    radius_mm: float = 0.03


def _default_legs() -> tuple[Leg, ...]:
    return tuple(Leg((x, side * y, -0.1), (d[0], side * d[1], d[2]))
                 for x, y, d in _LEGS for side in (1.0, -1.0))


@dataclass(frozen=True)
class FlyShape:
    """The shape of a fly, beyond the :class:`~hullrec.morphology.Morphology` constants.

    The body is the union of ``parts`` (ellipsoids, sagittally symmetric); the model turns it
    about ``y`` until its long principal axis is ``x_b``, centres it on its centroid and scales
    it to the morphology's body length (head to abdomen tip along ``x_b``). Defaults: the
    lab's 2.4 mm fly.

    Attributes
    ----------
    parts : tuple of (name, centre, semi_axes)
        Ellipsoids in mm (any scale: only proportions matter); one must be named ``thorax``
        (the pin stands on it).
    legs : tuple of Leg
        Added when :attr:`FlyModel.legs` is set; coordinates like ``parts``.
    wing_exponents : (a, b)
        Planform ``c(r) = c_max · x^a (1 − x)^b / max``, ``x = r / R``: ``(0.5, 0.5)`` is the
        ellipse; smaller ``a`` a broader base, larger ``b`` a more pointed tip.
    hinge_mm : (x, y, z) or None
        Left hinge in body coordinates from the body centroid (mm; the right one mirrored);
        None: from the morphology (``com_offset_mm`` + ``hinge_mm``).
    pin_base : (x, z) or None
        Where the pin stands, in the coordinates of ``parts`` (None: on top of the thorax).
    """

    parts: tuple = _BODY_PARTS
    legs: tuple[Leg, ...] = field(default_factory=_default_legs)
    wing_exponents: tuple[float, float] = (0.5, 0.5)
    hinge_mm: tuple[float, float, float] | None = None
    pin_base: tuple[float, float] | None = None

    def to_dict(self) -> dict:
        return {"parts": [{"name": n, "centre": list(c), "semi_axes": list(a)}
                          for n, c, a in self.parts],
                "legs": [asdict(g) for g in self.legs],
                "wing_exponents": list(self.wing_exponents),
                "hinge_mm": None if self.hinge_mm is None else list(self.hinge_mm),
                "pin_base": None if self.pin_base is None else list(self.pin_base)}


@dataclass(frozen=True, eq=False)
class FlyState:
    """The 12 degrees of freedom of one frame (docs/conventions.md), mm and radians.

    Attributes
    ----------
    position : numpy.ndarray, shape (3,)
        Body centroid in the lab frame (mm).
    yaw, pitch, roll : float
    left, right : tuple of float
        ``(stroke φ, deviation θ, wing pitch η)`` of each wing.
    """

    position: np.ndarray
    yaw: float
    pitch: float
    roll: float
    left: tuple[float, float, float]
    right: tuple[float, float, float]

    @property
    def rotation(self) -> np.ndarray:
        return body_rotation(self.yaw, self.pitch, self.roll)


@dataclass(frozen=True, eq=False)
class PosedPart:
    """One part in the lab frame as convex pieces.

    Attributes
    ----------
    pieces : tuple of numpy.ndarray, each (n, 3)
        Vertices (mm) of convex solids or convex planar polygons; the part is their union.
        (The projection of a convex piece is the convex hull of its projected vertices, which
        is how the renderer draws it.)
    """

    pieces: tuple[np.ndarray, ...]


def _ellipsoid(centre, axes, subdivisions):
    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.asarray(m.vertices) * axes + centre, np.asarray(m.faces)


def _cylinder(base, direction, length, radius, sections=16):
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    m = trimesh.creation.cylinder(radius=radius, height=length, sections=sections)
    # trimesh's cylinder is centred on the origin along z
    z = np.array([0.0, 0.0, 1.0])
    rot = trimesh.geometry.align_vectors(z, d)[:3, :3]
    v = np.asarray(m.vertices) @ rot.T + np.asarray(base) + d * length / 2
    return v, np.asarray(m.faces)


def _inside(points, ellipsoids) -> np.ndarray:
    """Whether points (n, 3) lie in any ellipsoid ``(centre, semi_axes, rotation)``."""
    inside = np.zeros(len(points), dtype=bool)
    for c, a, r in ellipsoids:
        local = (np.asarray(points) - c) @ r  # coordinates along the ellipsoid's axes
        inside |= np.sum((local / a) ** 2, axis=1) <= 1.0
    return inside


def _body_grid(ellipsoids, step: float) -> np.ndarray:
    reach = [np.sqrt((r**2) @ (a**2)) for _, a, r in ellipsoids]  # support along x, y, z
    lo = np.min([c - e for (c, _, _), e in zip(ellipsoids, reach, strict=True)], axis=0)
    hi = np.max([c + e for (c, _, _), e in zip(ellipsoids, reach, strict=True)], axis=0)
    axes = [np.arange(lo[k] + step / 2, hi[k], step) for k in range(3)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return g[_inside(g, ellipsoids)]


@functools.lru_cache(maxsize=16)
def _placement(parts: tuple, body_length_mm: float, step_fraction: float = 1 / 120):
    """Turn about y, scale and centre that put a body's long axis on x_b, centroid at 0.

    Returns ``(rotation (3, 3), scale, centring (3,))``: a point ``p`` of ``parts`` goes to
    ``scale · rotation @ p − centring``. The grid (``step_fraction`` of the length) puts the
    centroid and axis within a micrometre and 0.01°.
    """
    raw = [(np.asarray(c, float), np.asarray(a, float), np.eye(3)) for _, c, a in parts]
    extent = _x_extent(raw)
    g = _body_grid(raw, step_fraction * extent)
    q = g - g.mean(axis=0)
    cxx, cxz, czz = np.mean(q[:, 0] ** 2), np.mean(q[:, 0] * q[:, 2]), np.mean(q[:, 2] ** 2)
    ang = 0.5 * np.arctan2(2 * cxz, cxx - czz)  # the long axis in the x-z plane
    cos, sin = np.cos(ang), np.sin(ang)
    rot = np.array([[cos, 0.0, sin], [0.0, 1.0, 0.0], [-sin, 0.0, cos]])  # turns it onto x
    turned = [(rot @ c, a, rot) for c, a, _ in raw]
    scale = body_length_mm / _x_extent(turned)
    centroid = _body_grid(turned, step_fraction * extent).mean(axis=0)
    centroid[1] = 0.0  # sagittally symmetric
    return rot, float(scale), scale * centroid


def _x_extent(ellipsoids) -> float:
    """Exact extent along x of a union of ellipsoids (their support functions)."""
    reach = [np.sqrt(np.sum((r[0] * a) ** 2)) for _, a, r in ellipsoids]
    return float(max(c[0] + h for (c, _, _), h in zip(ellipsoids, reach, strict=True))
                 - min(c[0] - h for (c, _, _), h in zip(ellipsoids, reach, strict=True)))


@dataclass(frozen=True, eq=False)
class FlyModel:
    """Meshes of a fly, ready to be posed.

    Parameters
    ----------
    morphology : Morphology
        Body length, wing span and chord, leading-edge share, pin size and lean, hinges.
    legs : bool
        Add the shape's legs (by default six thin legs under the thorax).
    pin : bool
        Add the magnetic pin on the notum.
    subdivisions : int
        Icosphere subdivisions of the body ellipsoids (3: facets below 2 µm from the surface).
    shape : FlyShape
        Body parts, legs, planform exponents, hinge and pin positions.
    """

    morphology: Morphology = field(default_factory=Morphology)
    legs: bool = False
    pin: bool = True
    subdivisions: int = 3
    shape: FlyShape = field(default_factory=FlyShape)

    def __post_init__(self):
        m, sh = self.morphology, self.shape
        rot, scale, centring = _placement(tuple((n, tuple(c), tuple(a)) for n, c, a in sh.parts),
                                          float(m.body_length_mm))

        def place(p):
            return scale * np.asarray(p, float) @ rot.T - centring

        ellipsoids, parts = [], []
        for _name, c, a in sh.parts:
            centre, axes = place(c), scale * np.asarray(a, float)
            ellipsoids.append((centre, axes, rot))
            v, f = _ellipsoid(np.zeros(3), axes, self.subdivisions)
            parts.append((v @ rot.T + centre, f))
        object.__setattr__(self, "_ellipsoids", tuple(ellipsoids))
        legs = []
        if self.legs:
            for leg in sh.legs:
                legs.append(_cylinder(place(leg.root), rot @ np.asarray(leg.direction, float),
                                      leg.length_mm * scale, leg.radius_mm * scale, sections=8))
        object.__setattr__(self, "_body", tuple(parts + legs))
        thorax = {n: (c, a) for n, c, a in sh.parts}["thorax"]
        tc, ta = np.asarray(thorax[0], float), np.asarray(thorax[1], float)
        base = (tc[0], tc[2] + ta[2] * 0.9) if sh.pin_base is None else sh.pin_base
        top = place([base[0], 0.0, base[1]])
        tilt = m.pin_tilt_deg * np.pi / 180  # backward from z_b
        object.__setattr__(self, "_pin_base", top)
        object.__setattr__(self, "_pin_dir", np.array([-np.sin(tilt), 0.0, np.cos(tilt)]))
        object.__setattr__(self, "_pin", _cylinder(top, self._pin_dir, m.pin_length_mm,
                                                   m.pin_diameter_mm / 2, sections=16))
        object.__setattr__(self, "_wing", self._wing_mesh())

    def _wing_mesh(self, n: int = 40):
        """Flat planform in wing coordinates (r, w, 0), w toward the leading edge."""
        m = self.morphology
        r = m.wing_span_mm * (1 - np.cos(np.linspace(0, np.pi, n))) / 2  # denser at the ends
        c = self.chord_length_mm(r)
        le = np.column_stack([r, m.leading_edge_fraction * c, np.zeros(n)])
        te = np.column_stack([r, -(1 - m.leading_edge_fraction) * c, np.zeros(n)])
        v = np.concatenate([le, te])
        i = np.arange(n - 1)
        faces = np.concatenate([np.column_stack([i, i + 1, n + i]),
                                np.column_stack([i + 1, n + i + 1, n + i])])
        return v, faces

    def chord_length_mm(self, r_mm) -> np.ndarray:
        """Local chord (mm) at distance ``r_mm`` from the hinge (the shape's exponents)."""
        a, b = self.shape.wing_exponents
        span = self.morphology.wing_span_mm
        x = np.clip(np.asarray(r_mm, dtype=float) / span, 0.0, 1.0)
        peak = (a / (a + b)) ** a * (b / (a + b)) ** b
        return self.morphology.wing_chord_mm * x**a * (1 - x) ** b / peak

    @property
    def wing_area_mm2(self) -> float:
        """Planform area (mm², trapezoidal rule on the mesh outline)."""
        v = self._wing[0]
        n = len(v) // 2
        return float(np.trapezoid(v[:n, 1] - v[n:, 1], v[:n, 0]))

    # body-frame geometry -------------------------------------------------------------------
    def hinge_body(self, side: str) -> np.ndarray:
        """Wing hinge relative to the body centroid, body coordinates (mm)."""
        if self.shape.hinge_mm is not None:
            x, y, z = self.shape.hinge_mm
            return np.array([x, y if side == "left" else -y, z], float)
        m = self.morphology
        return np.asarray(m.com_offset_mm) + m.hinge_body_mm(side)

    @property
    def body_mesh(self) -> trimesh.Trimesh:
        """Body (and legs) in body coordinates, centred on the body centroid."""
        return trimesh.util.concatenate(
            [trimesh.Trimesh(v, f, process=False) for v, f in self._body])

    @property
    def pin_tip_body(self) -> np.ndarray:
        return self._pin_base + self._pin_dir * self.morphology.pin_length_mm

    def inside_body(self, points_body: np.ndarray) -> np.ndarray:
        """Whether body-frame points (mm, relative to the centroid) are inside the body."""
        return _inside(np.asarray(points_body, float), self._ellipsoids)

    # posing --------------------------------------------------------------------------------
    def wing_frames(self, state: FlyState):
        """Lab hinge (mm), span and chord unit vectors of both wings."""
        r_body = state.rotation
        r_sp = stroke_plane_rotation(r_body, self.morphology.beta)
        out = {}
        for side, angles in (("left", state.left), ("right", state.right)):
            s, c = wing_vectors(*angles, r_sp, side)
            hinge = np.asarray(state.position) + r_body @ self.hinge_body(side)
            out[side] = (hinge, s, c)
        return out

    def pose(self, state: FlyState) -> dict[str, PosedPart]:
        """Lab-frame ``body`` (with legs), ``pin``, ``left`` and ``right`` wing pieces."""
        r_body = state.rotation
        p = np.asarray(state.position, dtype=float)
        parts = {"body": PosedPart(tuple(v @ r_body.T + p for v, _ in self._body))}
        if self.pin:
            parts["pin"] = PosedPart((self._pin[0] @ r_body.T + p,))
        wv = self._wing[0]
        for side, (hinge, s, c) in self.wing_frames(state).items():
            parts[side] = PosedPart((hinge + wv[:, :1] * s + wv[:, 1:2] * c,))
        return parts
