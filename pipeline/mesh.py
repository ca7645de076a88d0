"""``hullrec export-mesh``: one frame's fitted fly as a 3D file (``.glb`` or ``.ply``).

The fly is posed by the frame's row of ``kinematics.csv`` in the gravity-aligned lab frame
(mm by default; docs/conventions.md, "Exported meshes"):

- ``body``: the default morphology's head, thorax and abdomen ellipsoids
  (:class:`pipeline.sim.flymodel.FlyModel`, scaled to ``body_length_mm``) at the measured
  centroid and body frame. hullrec measures the body's pose, not its shape: this body is a
  schematic one;
- ``left_wing``, ``right_wing``: the reconstruction's wing models (the planform the wings were
  fitted with, :func:`pipeline.fitted.posed_wings`) at the frame's stroke, deviation and wing
  pitch, from the movie's hinges to its measured span: flat polygons;
- ``hull`` (optional): the frame's voxels from ``hull/`` (``hullrec process --export-hull``)
  as cubes of the voxel size, coloured by label (body, pin, wings).

Pure functions build :mod:`trimesh` geometry; :func:`write_mesh` is the only one that reads
or writes files.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from hullrec.morphology import Morphology

from .errors import InputError
from .fitted import Pose, WingModel, frame_pose, frame_row, posed_wings, read_fitted_movie

__all__ = ["MESH_FORMATS", "MeshResult", "body_mesh", "fly_scene", "hull_mesh", "read_hull",
           "wing_mesh", "write_mesh"]

MESH_FORMATS = (".glb", ".ply")
#: Scale from millimetres to each unit a file may be written in.
UNITS = {"mm": 1.0, "m": 1e-3}
#: RGBA colours of the parts, and of the hull's labels (0 wings, 1 body, 2 pin).
COLOURS = {"body": (110, 85, 60, 255), "left_wing": (60, 140, 255, 150),
           "right_wing": (255, 140, 40, 150)}
HULL_COLOURS = {0: (150, 200, 255, 255), 1: (90, 90, 90, 255), 2: (200, 40, 40, 255)}


@dataclass(frozen=True)
class MeshResult:
    """What :func:`write_mesh` wrote: the file, the frame, the parts and the unit."""

    path: Path
    frame: int
    parts: tuple
    units: str


def body_mesh(pose: Pose, body_length_mm: float = Morphology().body_length_mm,
              subdivisions: int = 2) -> trimesh.Trimesh:
    """The schematic body (default morphology's ellipsoids) posed in the lab frame (mm)."""
    from .sim.flymodel import FlyModel

    fly = FlyModel(Morphology(body_length_mm=body_length_mm), legs=False, pin=False,
                   subdivisions=subdivisions)
    m = fly.body_mesh
    return trimesh.Trimesh(m.vertices @ pose.rotation.T + pose.position, m.faces,
                           process=False)


def wing_mesh(outline: np.ndarray) -> trimesh.Trimesh:
    """A flat wing polygon from its outline.

    Parameters
    ----------
    outline : numpy.ndarray, shape (2n, 3)
        Leading edge hinge to tip, then trailing edge tip to hinge
        (:func:`pipeline.fitted.posed_wings`).

    Returns
    -------
    trimesh.Trimesh
        The outline's vertices, triangulated as a strip between the two edges; each triangle
        twice, once facing either way, so that viewers that hide back faces show both sides.
    """
    k = len(outline) // 2
    i = np.arange(k - 1)
    lead, lead1, trail, trail1 = i, i + 1, 2 * k - 1 - i, 2 * k - 2 - i
    faces = np.concatenate([np.column_stack([lead, lead1, trail]),
                            np.column_stack([lead1, trail1, trail])])
    keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & \
        (faces[:, 0] != faces[:, 2])
    faces = faces[keep]
    return trimesh.Trimesh(np.asarray(outline, float), np.concatenate([faces, faces[:, ::-1]]),
                           process=False)


def hull_mesh(points: np.ndarray, label: np.ndarray, voxel_mm: float) -> trimesh.Trimesh:
    """Voxels as axis-aligned cubes of side ``voxel_mm`` (lab frame, mm), coloured by label."""
    cube = trimesh.creation.box(extents=(voxel_mm,) * 3)
    n, nv, nf = len(points), len(cube.vertices), len(cube.faces)
    verts = (cube.vertices[None] + np.asarray(points, float)[:, None]).reshape(-1, 3)
    faces = (cube.faces[None] + nv * np.arange(n)[:, None, None]).reshape(-1, 3)
    colours = np.array([HULL_COLOURS.get(int(v), HULL_COLOURS[0]) for v in range(3)],
                       np.uint8)[np.clip(np.asarray(label, int), 0, 2)]
    mesh = trimesh.Trimesh(verts, faces, process=False)
    mesh.visual.face_colors = np.repeat(colours, nf, axis=0)
    return mesh


def fly_scene(pose: Pose, model: WingModel, *, body_length_mm: float | None = None,
              hull: tuple | None = None) -> dict[str, trimesh.Trimesh]:
    """The posed fly's parts: ``body``, the measured wings, and the ``hull`` if given.

    Parameters
    ----------
    pose : pipeline.fitted.Pose
        A measured frame.
    model : pipeline.fitted.WingModel
    body_length_mm : float, optional
        Length of the schematic body (default: the default morphology's, 2.4 mm).
    hull : (points, label, voxel_mm), optional
        :func:`read_hull`.

    Returns
    -------
    dict of str to trimesh.Trimesh
        Lab frame, mm, coloured (:data:`COLOURS`).
    """
    parts = {"body": body_mesh(pose, body_length_mm or Morphology().body_length_mm)}
    for side, outline in posed_wings(pose, model).items():
        parts[f"{side}_wing"] = wing_mesh(outline)
    for name, mesh in parts.items():
        mesh.visual.face_colors = np.tile(np.array(COLOURS[name], np.uint8),
                                          (len(mesh.faces), 1))
    if hull is not None:
        parts["hull"] = hull_mesh(*hull)
    return parts


def read_hull(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray, float]:
    """``points`` (N, 3, mm), ``label`` (N,) and ``voxel_mm`` of a ``hull/NNNNNN.npz``.

    Raises
    ------
    InputError
        The file is missing or unreadable.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no hull saved for this frame (process the movie with "
                         "--export-hull)")
    try:
        with np.load(path) as z:
            points = np.asarray(z["points"], float).reshape(-1, 3)
            label = np.asarray(z["label"]).reshape(-1)
            voxel = float(z["voxel_mm"])
    except (OSError, ValueError, KeyError, EOFError) as exc:
        raise InputError(f"{path}: unreadable hull ({type(exc).__name__})") from None
    if len(label) != len(points) or not voxel > 0:
        raise InputError(f"{path}: points and labels differ in length, or no voxel size")
    return points, label, voxel


def _ply_with_comments(data: bytes, comments: list[str]) -> bytes:
    """A PLY file with ``comment`` lines added after its ``format`` line."""
    head_end = data.index(b"end_header")
    header = data[:head_end].split(b"\n")
    fmt = next(i for i, line in enumerate(header) if line.startswith(b"format"))
    lines = [f"comment {c}".encode() for c in comments]
    return b"\n".join(header[:fmt + 1] + lines + header[fmt + 1:]) + data[head_end:]


def write_mesh(out_dir: str | os.PathLike, frame: int, path: str | os.PathLike | None = None,
               *, hull: bool = False, units: str = "mm",
               body_length_mm: float | None = None) -> MeshResult:
    """Export frame ``frame`` of a processed movie as ``.glb`` or ``.ply``.

    Parameters
    ----------
    out_dir : path-like
        ``OUT/MOVIE``.
    frame : int
        A ``frame`` number of its ``kinematics.csv``.
    path : path-like, optional
        The file (its suffix chooses the format); default ``OUT/MOVIE/frame_NNNNNN.glb``.
    hull : bool
        Add the frame's voxels from ``OUT/MOVIE/hull/``.
    units : {"mm", "m"}
        Unit of the coordinates written.
    body_length_mm : float, optional
        Length of the schematic body.

    Raises
    ------
    InputError
        Unreadable outputs, a frame not in the table or not measured, no hull saved, an
        unknown format or unit.
    """
    from calibration.io import atomic_write_bytes

    fitted = read_fitted_movie(out_dir)
    out = fitted.path
    dest = Path(path) if path is not None else out / f"frame_{frame:06d}.glb"
    if dest.suffix.lower() not in MESH_FORMATS:
        raise InputError(f"{dest}: unknown mesh format (use {' or '.join(MESH_FORMATS)})")
    if units not in UNITS:
        raise InputError(f"unknown unit {units!r} (use {' or '.join(UNITS)})")
    row = frame_row(fitted.table, frame, str(out / "kinematics.csv"))
    pose = frame_pose(fitted.table, row)
    if not pose.measured:
        r = fitted.table.iloc[row]
        why = ", ".join(f"{k} {r[k]}" for k in ("status", "body_quality") if k in r)
        raise InputError(f"{out / 'kinematics.csv'}: frame {frame} was not measured"
                         + (f" ({why})" if why else ""))
    # hull files are named by reader index, which is the table row (one row per frame)
    voxels = read_hull(out / "hull" / f"{row:06d}.npz") if hull else None
    parts = fly_scene(pose, fitted.model, body_length_mm=body_length_mm, hull=voxels)
    k = UNITS[units]
    for mesh in parts.values():
        mesh.apply_scale(k)
    meta = {"generator": "hullrec export-mesh", "movie": fitted.name, "frame": int(frame),
            "units": units, "frame_of_reference": "lab, gravity-aligned, z up",
            "parts": list(parts)}
    if dest.suffix.lower() == ".glb":
        scene = trimesh.Scene()
        for name, mesh in parts.items():
            scene.add_geometry(mesh, geom_name=name, node_name=name)
        scene.metadata.update(meta)
        data = scene.export(file_type="glb")
    else:
        mesh = trimesh.util.concatenate(list(parts.values()))
        data = _ply_with_comments(mesh.export(file_type="ply"),
                                  [f"{key} {json.dumps(v)}" for key, v in meta.items()])
    atomic_write_bytes(dest, data)
    return MeshResult(path=dest, frame=int(frame), parts=tuple(parts), units=units)
