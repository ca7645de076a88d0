"""Fly morphology: the constants shared by the simulator, the renderer and the aerodynamics.

Defaults are the constants of the lab's 2015 simulation (docs/reference.md, "Morphology defaults"),
for *Drosophila melanogaster* carrying the magnetic pin. Lengths in millimetres, masses in
milligrams, angles in degrees, as in the files; the ``*_si`` helpers convert once.

Frames: body-fixed vectors are given in body coordinates ``(x_b, y_b, z_b)`` relative to the
body centroid (the state position, docs/conventions.md), except the hinge, which the lab gives in
stroke-plane coordinates ``(f, y_b, n)`` relative to the centre of mass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

__all__ = ["Morphology"]


@dataclass(frozen=True)
class Morphology:
    """Shape, mass and wing geometry of a fly.

    Attributes
    ----------
    mass_mg : float
        Total mass, pin included (docs/reference.md: 1.1 mg).
    pitch_inertia_kg_m2 : float
        Pitch moment of inertia about the centre of mass (docs/reference.md: 0.506e-12 kg m²).
    body_length_mm : float
        Head to abdomen tip (2.4 mm).
    thorax_width_mm : float
        (≈ 0.78 mm).
    com_offset_mm : tuple
        Centre of mass relative to the body centroid, body frame: the pin shifts it ≈ 0.2 mm
        dorsally (docs/reference.md).
    hinge_mm : tuple
        Left wing hinge relative to the centre of mass in stroke-plane coordinates
        ``(f, y_b, n)``: 0.18 mm anterior, 0.60 mm along the normal (docs/reference.md),
        0.25 mm to the left (the reference gives no lateral offset: this puts the hinge on the
        dorsal side of the thorax). The right hinge is its mirror. The lateral offset does
        not enter the pitch dynamics.
    wing_span_mm, wing_chord_mm : float
        Span R (2.5 mm) and maximum chord (0.7 mm) of the elliptical planform.
    leading_edge_fraction : float
        Fraction of the local chord ahead of the span axis (hinge-to-tip line).
    r2_squared : float
        Non-dimensional second moment of wing area (0.313).
    cop_span_fraction : float
        Centre of pressure along the span (0.7), at the chord centre.
    stroke_plane_deg : float
        Stroke-plane angle beta to the body axis (45°).
    pin_length_mm, pin_diameter_mm, pin_tilt_deg : float
        The ferromagnetic pin on the notum, in the sagittal plane, tilted backward from z_b.
    air_density : float
        kg/m³ (1.2041).
    gravity : float
        m/s² (9.8).
    """

    mass_mg: float = 1.1
    pitch_inertia_kg_m2: float = 0.506e-12
    body_length_mm: float = 2.4
    thorax_width_mm: float = 0.78
    com_offset_mm: tuple[float, float, float] = (0.0, 0.0, 0.2)
    hinge_mm: tuple[float, float, float] = (0.18, 0.25, 0.60)
    wing_span_mm: float = 2.5
    wing_chord_mm: float = 0.7
    leading_edge_fraction: float = 0.4
    r2_squared: float = 0.313
    cop_span_fraction: float = 0.7
    stroke_plane_deg: float = 45.0
    pin_length_mm: float = 1.75
    pin_diameter_mm: float = 0.15
    pin_tilt_deg: float = 20.0
    air_density: float = 1.2041
    gravity: float = 9.8

    @property
    def wing_area_mm2(self) -> float:
        """Area of the elliptical planform, π/4 · R · c_max (≈ 1.374 mm²)."""
        return math.pi / 4 * self.wing_span_mm * self.wing_chord_mm

    def chord_length_mm(self, r_mm) -> np.ndarray:
        """Local chord (mm) at distance ``r_mm`` from the hinge along the span."""
        x = 2 * np.asarray(r_mm, dtype=float) / self.wing_span_mm - 1
        return self.wing_chord_mm * np.sqrt(np.clip(1 - x**2, 0.0, None))

    @property
    def cop_chord_offset_mm(self) -> float:
        """Chord centre at the centre of pressure, along ``c`` from the span axis (mm)."""
        c = float(self.chord_length_mm(self.cop_span_fraction * self.wing_span_mm))
        return (self.leading_edge_fraction - 0.5) * c

    @property
    def beta(self) -> float:
        """Stroke-plane angle in radians."""
        return math.radians(self.stroke_plane_deg)

    def hinge_body_mm(self, side: str = "left") -> np.ndarray:
        """Hinge relative to the centre of mass in body coordinates (mm), shape (3,)."""
        f_, y_, n_ = self.hinge_mm
        b = self.beta
        sign = 1.0 if side == "left" else -1.0
        # f = cos(b) x_b - sin(b) z_b ; n = sin(b) x_b + cos(b) z_b
        return np.array([f_ * math.cos(b) + n_ * math.sin(b), sign * y_,
                         -f_ * math.sin(b) + n_ * math.cos(b)])

    def to_dict(self) -> dict:
        """Plain values for ``truth.json``."""
        return {f.name: getattr(self, f.name) for f in fields(self)}
