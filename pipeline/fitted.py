"""A processed movie's fitted fly: the model of ``reconstruction.json`` posed by each frame of
``kinematics.csv``, for drawing it over the frames (:mod:`pipeline.overlay`) or exporting it
in 3D (:mod:`pipeline.mesh`).

The wing model is the one the reconstruction fitted and the self-check projects
(:func:`hullrec.selfcheck.wing_outlines`): a flat planform (:class:`hullrec.wingfit.Planform`:
``chord_ratio`` × span at its widest, tapering to root and tip by its two exponents,
``leading_edge_fraction`` of the local chord ahead of the span axis) as measured from the movie
(``reconstruction.json`` ``wing_planform``; the settings' values and an ellipse for outputs
made before it was recorded), from each hinge
(``hinges_body_mm``) to the measured tip extension (``wing_planform`` ``tip_extension``; the
settings' for older outputs) × the wing's median span (``wing_span_mm``), turned
by the frame's stroke, deviation and wing pitch about the stroke plane at 45° to the body axis.
Everything is in the gravity-aligned lab frame of the calibration, in millimetres.

The body is the movie's own, measured: the self-check's body template
(:func:`hullrec.selfcheck.body_template`), which ``hullrec process`` saves as
``OUT/MOVIE/body_template.npz`` (:func:`write_body_template`, :func:`read_body_template`).
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile
import zlib
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import pandas as pd

from hullrec.angles import body_rotation
from hullrec.config import ReconstructionConfig
from hullrec.selfcheck import wing_outlines
from hullrec.wingfit import Planform

from .analysis.files import read_csv
from .errors import InputError
from .tables import KINEMATICS_COLUMNS

__all__ = ["STROKE_PLANE", "TEMPLATE_FILE", "BodyTemplate", "FittedMovie", "Pose", "WingModel",
           "frame_pose", "frame_row", "posed_wings", "read_body_template", "read_fitted_movie",
           "write_body_template"]

#: Stroke-plane angle to the body axis used by the reconstruction (radians, 45°).
STROKE_PLANE = math.pi / 4

#: The body template's file in a movie's outputs.
TEMPLATE_FILE = "body_template.npz"

SIDES = ("left", "right")


@dataclass(frozen=True)
class WingModel:
    """The movie's wing model.

    Attributes
    ----------
    hinges : dict of str to numpy.ndarray, shape (3,)
        Hinges in body coordinates from the body centroid (mm).
    spans : dict of str to float
        Hinge-to-tip length of each wing model (mm): ``tip_extension`` × median span.
    planform : hullrec.wingfit.Planform
        The wing planform measured from the movie.
    tip_extension : float, optional
        The model's span over the hull's (measured with the planform; None: the settings').
    beta : float
        Stroke-plane angle (radians).
    """

    hinges: dict
    spans: dict
    planform: Planform
    tip_extension: float | None = None
    beta: float = STROKE_PLANE


@dataclass(frozen=True)
class BodyTemplate:
    """The movie's measured body: where most sampled frames agree there is body.

    Attributes
    ----------
    points : numpy.ndarray, shape (m, 3)
        Voxel centres in body coordinates ``(x_b, y_b, z_b)`` relative to the body centroid
        (mm; on the lattice of ``voxel_mm``); empty when no frame could be used.
    voxel_mm : float
        Voxel edge (mm).
    source : str
        Where it came from (the file read, or how it was measured), for messages.
    """

    points: np.ndarray
    voxel_mm: float
    source: str = ""


@dataclass(frozen=True)
class Pose:
    """One frame of the fitted fly.

    Attributes
    ----------
    frame : int
        The ``frame`` number of ``kinematics.csv``.
    position : numpy.ndarray, shape (3,)
        Body centroid (mm, lab frame).
    rotation : numpy.ndarray, shape (3, 3)
        Body frame, columns ``x_b, y_b, z_b`` in lab coordinates.
    wings : dict of str to tuple
        ``(phi, theta, eta)`` per side (radians; NaN where the wing is not measured).
    """

    frame: int
    position: np.ndarray
    rotation: np.ndarray
    wings: dict

    @property
    def measured(self) -> bool:
        """Whether the body is known (position and frame finite)."""
        return bool(np.isfinite(self.position).all() and np.isfinite(self.rotation).all())


@dataclass(frozen=True)
class FittedMovie:
    """What ``OUT/MOVIE`` says about its fly.

    Attributes
    ----------
    path : Path
        ``OUT/MOVIE``.
    table : pandas.DataFrame
        ``kinematics.csv``.
    info : dict
        ``reconstruction.json``.
    config : ReconstructionConfig
        Its ``settings``.
    model : WingModel
    """

    path: Path
    table: pd.DataFrame
    info: dict
    config: ReconstructionConfig
    model: WingModel

    @property
    def name(self) -> str:
        return self.path.resolve().name


def read_fitted_movie(out_dir: str | os.PathLike) -> FittedMovie:
    """Read ``kinematics.csv`` and ``reconstruction.json`` of a processed movie.

    Raises
    ------
    InputError
        A missing or unreadable file, or one without the keys or columns needed.
    """
    out = Path(out_dir)
    if not out.is_dir():
        raise InputError(f"{out}: not a folder (give OUT/MOVIE, made by hullrec process)")
    rj = out / "reconstruction.json"
    try:
        info = json.loads(rj.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{out}: no reconstruction.json (not the output of a complete "
                         "hullrec process run)") from None
    except (OSError, ValueError) as exc:
        raise InputError(f"{rj}: unreadable ({type(exc).__name__})") from None
    if not isinstance(info, dict):
        raise InputError(f"{rj}: not a JSON object")
    missing = [k for k in ("hinges_body_mm", "wing_span_mm", "settings", "cameras")
               if k not in info]
    if missing:
        raise InputError(f"{rj}: no {', '.join(missing)}")
    known = {f.name for f in fields(ReconstructionConfig)}
    try:
        cfg = ReconstructionConfig(**{k: v for k, v in dict(info["settings"]).items()
                                      if k in known})
        hinges = {s: np.asarray(info["hinges_body_mm"][s], float).reshape(3) for s in SIDES}
        # the planform measured from the movie (outputs made before it: the settings')
        plan = info.get("wing_planform") or {}
        ext = float(plan.get("tip_extension", cfg.tip_extension))
        spans = {s: ext * float(info["wing_span_mm"][s]) for s in SIDES}
        planform = Planform(
            chord_ratio=float(plan.get("chord_ratio", cfg.chord_ratio)),
            leading_edge_fraction=float(plan.get("leading_edge_fraction",
                                                 cfg.leading_edge_fraction)),
            base_exponent=float(plan.get("base_exponent", 0.5)),
            tip_exponent=float(plan.get("tip_exponent", 0.5)))
    except (TypeError, ValueError, KeyError, AttributeError) as exc:
        raise InputError(f"{rj}: bad settings, hinges, spans or wing planform ({exc})") from None
    table = read_csv(out / "kinematics.csv")
    absent = [c for c in KINEMATICS_COLUMNS if c not in table]
    if absent:
        raise InputError(f"{out / 'kinematics.csv'}: no column {', '.join(absent)}")
    if len(table) == 0:
        raise InputError(f"{out / 'kinematics.csv'}: no rows")
    model = WingModel(hinges=hinges, spans=spans, planform=planform, tip_extension=ext)
    return FittedMovie(path=out, table=table, info=info, config=cfg, model=model)


def frame_row(table: pd.DataFrame, frame: int, name: str = "kinematics.csv") -> int:
    """The row index of ``frame`` in a kinematics table.

    Raises
    ------
    InputError
        No such frame (the message gives the table's range).
    """
    hit = np.flatnonzero(table["frame"].to_numpy() == frame)
    if not len(hit):
        f = table["frame"]
        raise InputError(f"{name}: no frame {frame} (frames {f.min()}..{f.max()})")
    return int(hit[0])


def frame_pose(table: pd.DataFrame, row: int) -> Pose:
    """The pose of row ``row`` of a kinematics table (degrees in the table, radians out)."""
    r = table.iloc[row]
    pos = np.array([r["x_mm"], r["y_mm"], r["z_mm"]], float)
    yaw, pitch, roll = np.radians([r["body_yaw_deg"], r["body_pitch_deg"],
                                   r["body_roll_deg"]]).astype(float)
    wings = {s: tuple(math.radians(float(r[f"{s}_{a}_deg"]))
                      for a in ("stroke", "deviation", "pitch")) for s in SIDES}
    return Pose(frame=int(r["frame"]), position=pos, rotation=body_rotation(yaw, pitch, roll),
                wings=wings)


def posed_wings(pose: Pose, model: WingModel, n: int = 24) -> dict[str, np.ndarray]:
    """Outlines of the posed wing models, lab frame (mm).

    Returns
    -------
    dict of str to numpy.ndarray, shape (2n, 3)
        Per measured wing: leading edge hinge to tip, then trailing edge back (point 0 the
        hinge, point ``n - 1`` the tip); see :func:`hullrec.selfcheck.wing_outlines`.
    """
    if not pose.measured:
        return {}
    return wing_outlines(position=pose.position, rotation=pose.rotation, wings=pose.wings,
                         hinges=model.hinges, spans=model.spans, beta=model.beta,
                         planform=model.planform, n=n)


def write_body_template(path: str | os.PathLike, template: BodyTemplate) -> None:
    """Save a body template as ``.npz`` (``points``, float64 (m, 3), body coordinates, mm;
    ``voxel_mm``), atomically."""
    from calibration.io import atomic_write_bytes

    buf = io.BytesIO()
    np.savez_compressed(buf, points=np.asarray(template.points, float).reshape(-1, 3),
                        voxel_mm=float(template.voxel_mm))
    atomic_write_bytes(path, buf.getvalue())


def read_body_template(path: str | os.PathLike) -> BodyTemplate:
    """Read a ``body_template.npz`` (:func:`write_body_template`).

    Raises
    ------
    InputError
        The file is missing or unreadable, its points are not (m, 3) finite numbers, or its
        voxel size is not positive.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            points = np.asarray(z["points"], float)
            voxel = float(z["voxel_mm"])
    except FileNotFoundError:
        raise InputError(f"{path}: no body template") from None
    except (OSError, ValueError, KeyError, EOFError, TypeError, zipfile.BadZipFile,
            zlib.error) as exc:
        raise InputError(f"{path}: unreadable body template ({type(exc).__name__})") from None
    if points.ndim != 2 or points.shape[1] != 3 or not np.isfinite(points).all():
        raise InputError(f"{path}: body template points are not finite (m, 3) coordinates")
    if not (np.isfinite(voxel) and voxel > 0):
        raise InputError(f"{path}: body template voxel_mm is not a positive number")
    return BodyTemplate(points=points, voxel_mm=voxel, source=str(path))
