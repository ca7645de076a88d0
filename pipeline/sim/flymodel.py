"""A 3D fly for the renderer: body (head, thorax, abdomen), pin, optional legs, two wings.

Parts are trimesh meshes in local frames, posed by the 12-DOF state of docs/conventions.md:

- body parts and legs in body coordinates, relative to the body centroid (the state position:
  the centroid of head + thorax + abdomen, without wings, pin or legs);
- the pin on the notum, in the sagittal plane, tilted backward;
- each wing as a flat elliptical planform in wing coordinates ``(r, w)``: ``r`` along the span
  from the hinge, ``w`` along the chord toward the leading edge, posed as
  ``X = hinge + r s + w c`` with ``s, c`` from :func:`hullrec.angles.wing_vectors`.

Lengths in millimetres, angles in radians.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
import trimesh

from hullrec.angles import body_rotation, stroke_plane_rotation, wing_vectors
from hullrec.morphology import Morphology

__all__ = ["FlyModel", "FlyState", "PosedPart"]

# Ellipsoids for a 2.4 mm fly: (centre, semi-axes) in body coordinates before centring (mm).
# The centres are placed so that the long principal axis of the body volume is exactly x_b
# (within 0.001°): x_b is the body's long axis, as a reconstruction measures it.
_BODY_PARTS = {
    "head": ((0.971, 0.0, -0.018), (0.22, 0.30, 0.25)),
    "thorax": ((0.43, 0.0, 0.147), (0.48, 0.39, 0.45)),
    "abdomen": ((-0.53, 0.0, 0.094), (0.68, 0.33, 0.31)),
}
_LEGS = [  # (root x, root y) on the ventral thorax, direction (x, y, z) in body coordinates
    (0.62, 0.10, (0.5, 0.5, -1.0)), (0.40, 0.12, (0.0, 0.6, -1.0)), (0.18, 0.10, (-0.6, 0.5, -1.0)),
]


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


def _inside_body(points, centring):
    inside = np.zeros(len(points), dtype=bool)
    for centre, axes in _BODY_PARTS.values():
        c = np.asarray(centre) - centring
        inside |= np.sum(((points - c) / np.asarray(axes)) ** 2, axis=1) <= 1.0
    return inside


@functools.lru_cache(maxsize=4)
def _centroid(step: float) -> tuple[float, float, float]:
    lo = np.min([np.subtract(c, a) for c, a in _BODY_PARTS.values()], axis=0)
    hi = np.max([np.add(c, a) for c, a in _BODY_PARTS.values()], axis=0)
    axes = [np.arange(lo[k] + step / 2, hi[k], step) for k in range(3)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return tuple(g[_inside_body(g, np.zeros(3))].mean(axis=0))


def body_centroid(scale: float = 1.0, step: float = 0.01) -> np.ndarray:
    """Centroid (mm) of the union of the body ellipsoids, before centring (grid of ``step``).

    The grid error of the centroid is far below a micrometre.
    """
    return scale * np.asarray(_centroid(step))


@dataclass(frozen=True, eq=False)
class FlyModel:
    """Meshes of a fly, ready to be posed.

    Parameters
    ----------
    morphology : Morphology
    legs : bool
        Add six thin legs under the thorax.
    pin : bool
        Add the magnetic pin on the notum.
    subdivisions : int
        Icosphere subdivisions of the body ellipsoids (3: facets below 2 µm from the surface).
    """

    morphology: Morphology = field(default_factory=Morphology)
    legs: bool = False
    pin: bool = True
    subdivisions: int = 3

    def __post_init__(self):
        m = self.morphology
        scale = m.body_length_mm / 2.4
        centring = body_centroid() * scale
        parts = [_ellipsoid(np.asarray(c) * scale - centring, np.asarray(a) * scale,
                            self.subdivisions) for c, a in _BODY_PARTS.values()]
        legs = []
        if self.legs:
            for x, y, d in _LEGS:
                for side in (1.0, -1.0):
                    base = np.array([x, side * y, -0.1]) * scale - centring
                    legs.append(_cylinder(base, (d[0], side * d[1], d[2]), 1.0 * scale,
                                          0.03 * scale, sections=8))
        object.__setattr__(self, "_body", tuple(parts + legs))
        tc, ta = _BODY_PARTS["thorax"]
        top = np.array([tc[0], 0.0, tc[2] + ta[2] * 0.9]) * scale - centring
        tilt = m.pin_tilt_deg * np.pi / 180
        object.__setattr__(self, "_pin_base", top)
        object.__setattr__(self, "_pin_dir", np.array([-np.sin(tilt), 0.0, np.cos(tilt)]))
        object.__setattr__(self, "_pin", _cylinder(top, self._pin_dir, m.pin_length_mm,
                                                   m.pin_diameter_mm / 2, sections=16))
        object.__setattr__(self, "_wing", self._wing_mesh())

    def _wing_mesh(self, n: int = 40):
        """Flat elliptical planform in wing coordinates (r, w, 0), w toward the leading edge."""
        m = self.morphology
        r = m.wing_span_mm * (1 - np.cos(np.linspace(0, np.pi, n))) / 2  # denser at the ends
        c = m.chord_length_mm(r)
        le = np.column_stack([r, m.leading_edge_fraction * c, np.zeros(n)])
        te = np.column_stack([r, -(1 - m.leading_edge_fraction) * c, np.zeros(n)])
        v = np.concatenate([le, te])
        i = np.arange(n - 1)
        faces = np.concatenate([np.column_stack([i, i + 1, n + i]),
                                np.column_stack([i + 1, n + i + 1, n + i])])
        return v, faces

    # body-frame geometry -------------------------------------------------------------------
    def hinge_body(self, side: str) -> np.ndarray:
        """Wing hinge relative to the body centroid, body coordinates (mm)."""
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
        scale = self.morphology.body_length_mm / 2.4
        return _inside_body(np.asarray(points_body) / scale, body_centroid())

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
