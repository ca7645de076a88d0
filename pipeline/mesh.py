"""``hullrec export-mesh``: one frame's fitted fly as a 3D file (``.glb`` or ``.ply``).

The fly is posed by the frame's row of ``kinematics.csv`` in the gravity-aligned lab frame
(mm by default; docs/conventions.md, "Exported meshes"):

- ``body``: the movie's own body, measured: the surface of its body template (the body
  voxels of sampled frames carried into body coordinates and kept where most agree,
  :func:`hullrec.selfcheck.body_template`, saved as ``OUT/MOVIE/body_template.npz`` by
  ``hullrec process``, else measured again from the movie, :mod:`pipeline.source`), lightly
  smoothed (:func:`template_surface`), at the frame's centroid and body frame. Only on request
  (``schematic_body``) is it the default morphology's three ellipsoids instead
  (:func:`schematic_body_mesh`), an assumed shape;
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
import logging
import os
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from scipy import ndimage

from hullrec.morphology import Morphology

from .errors import InputError
from .fitted import Pose, WingModel, frame_pose, frame_row, posed_wings, read_fitted_movie

__all__ = ["MESH_FORMATS", "SMOOTHING_PASSES", "MeshResult", "fly_scene", "hull_mesh",
           "mesh_file_name", "posed_mesh", "read_hull", "schematic_body_mesh",
           "template_surface", "wing_mesh", "write_mesh"]

log = logging.getLogger(__name__)

MESH_FORMATS = (".glb", ".ply")
#: Scale from millimetres to each unit a file may be written in.
UNITS = {"mm": 1.0, "m": 1e-3}
#: RGBA colours of the parts, and of the hull's labels (0 wings, 1 body, 2 pin).
COLOURS = {"body": (110, 85, 60, 255), "left_wing": (60, 140, 255, 150),
           "right_wing": (255, 140, 40, 150)}
HULL_COLOURS = {0: (150, 200, 255, 255), 1: (90, 90, 90, 255), 2: (200, 40, 40, 255)}
#: Taubin smoothing passes (shrink, then inflate) over the template's voxel surface: enough to
#: take the voxel steps off, little enough to keep each vertex within a voxel of the surface.
SMOOTHING_PASSES = 10


@dataclass(frozen=True)
class MeshResult:
    """What :func:`write_mesh` wrote: the file, the frame, the parts, the unit and the body
    (``"measured"`` or ``"schematic"``)."""

    path: Path
    frame: int
    parts: tuple
    units: str
    body: str = "measured"


def _corner_pieces() -> tuple[np.ndarray, np.ndarray]:
    """The eight voxels about a lattice point (offsets ``_CUBE``, bit ``4 dx + 2 dy + dz``)
    and, for each of the 256 patterns of them, each voxel's piece: the lowest bit of the
    voxels of the pattern joined to it face to face."""
    cube = np.array([(i >> 2 & 1, i >> 1 & 1, i & 1) for i in range(8)])
    table = np.zeros((256, 8), np.int64)
    for pattern in range(256):
        label = list(range(8))
        full = [i for i in range(8) if pattern >> i & 1]
        changed = True
        while changed:
            changed = False
            for i in full:
                for j in full:
                    if np.abs(cube[i] - cube[j]).sum() == 1 and label[j] > label[i]:
                        label[j] = label[i]
                        changed = True
        table[pattern] = label
    return cube, table


_CUBE, _CORNER_PIECES = _corner_pieces()


def _shifted(shape: tuple, b: int, c: int, db: int, dc: int) -> tuple:
    """The slice of an array of ``shape`` shifted by ``db`` along axis ``b`` and ``dc`` along
    ``c`` (0 or 1), one short along both: its four shifts cover each 2 × 2 window."""
    s = [slice(None)] * 3
    s[b] = slice(db, shape[b] - 1 + db)
    s[c] = slice(dc, shape[c] - 1 + dc)
    return tuple(s)


def _join_edge_contacts(occ: np.ndarray) -> np.ndarray:
    """Voxels that meet only along an edge joined: wherever two full and two empty voxels
    alternate about an edge, the two empty ones are filled (both: no side is preferred),
    until no such edge is left. Their surface would otherwise have an edge of four faces."""
    occ = occ.copy()
    while True:
        fill = np.zeros_like(occ)
        for b, c in ((1, 2), (2, 0), (0, 1)):  # the edges along axis 0, 1, 2
            w = {(i, j): _shifted(occ.shape, b, c, i, j) for i in (0, 1) for j in (0, 1)}
            p = {k: occ[v] for k, v in w.items()}
            diag = p[0, 0] & p[1, 1] & ~p[1, 0] & ~p[0, 1]
            anti = p[1, 0] & p[0, 1] & ~p[0, 0] & ~p[1, 1]
            fill[w[1, 0]] |= diag
            fill[w[0, 1]] |= diag
            fill[w[0, 0]] |= anti
            fill[w[1, 1]] |= anti
        if not fill.any():
            return occ
        occ |= fill


def template_surface(points: np.ndarray, voxel_mm: float, *,
                     smoothing: int = SMOOTHING_PASSES) -> trimesh.Trimesh:
    """The surface of a voxel body (body coordinates, mm).

    The voxels' outer faces (each face between a voxel and an empty neighbour) as a closed,
    consistently wound triangle mesh with shared corners, then
    ``smoothing`` passes of Taubin's λ|μ filter (λ = 0.5, μ = −0.53), which takes off the
    voxel steps with little shrinking.

    Every edge bounds exactly two faces: cavities are filled first; where two voxels meet
    only along an edge, the two empty voxels beside that edge are filled; voxels that meet
    only at a corner keep their own copies of it.

    Parameters
    ----------
    points : numpy.ndarray, shape (m, 3)
        Voxel centres on a lattice of spacing ``voxel_mm`` through the origin
        (:func:`hullrec.selfcheck.body_template`; body coordinates, mm).
    voxel_mm : float
        Voxel edge (mm).
    smoothing : int
        Filter passes; 0 keeps the exact voxel surface (its volume is ``m`` voxels plus any
        filled).

    Returns
    -------
    trimesh.Trimesh
        Outward normals; empty when ``points`` is.

    Raises
    ------
    ValueError
        ``points`` not (m, 3), or ``voxel_mm`` not positive.
    """
    pts = np.asarray(points, float)
    if pts.ndim != 2 or pts.shape[1] != 3 or not voxel_mm > 0:
        raise ValueError("points must be (m, 3) and voxel_mm positive")
    if not len(pts):
        return trimesh.Trimesh(np.empty((0, 3)), np.empty((0, 3), int), process=False)
    keys = np.rint(pts / voxel_mm).astype(np.int64)
    lo = keys.min(axis=0) - 1  # one empty voxel of margin on every side
    occ = np.zeros(tuple(keys.max(axis=0) - lo + 2), bool)
    occ[tuple((keys - lo).T)] = True
    occ = ndimage.binary_fill_holes(_join_edge_contacts(ndimage.binary_fill_holes(occ)))
    quads, owners = [], []
    eye = np.eye(3, dtype=np.int64)
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3  # e_b × e_c = e_a: the quad faces +a
        for step in (1, -1):
            nb = np.zeros_like(occ)
            src = [slice(None)] * 3
            dst = [slice(None)] * 3
            if step == 1:
                src[a], dst[a] = slice(1, None), slice(None, -1)
            else:
                src[a], dst[a] = slice(None, -1), slice(1, None)
            nb[tuple(dst)] = occ[tuple(src)]  # nb[i] = occ[i + step e_a]
            vox = np.argwhere(occ & ~nb)
            # corners: lattice point j is the corner at voxel index j - 1/2 on each axis
            base = vox + (eye[a] if step == 1 else 0)
            q = np.stack([base, base + eye[b], base + eye[b] + eye[c], base + eye[c]], axis=1)
            quads.append(q if step == 1 else q[:, ::-1])
            owners.append(vox)
    corners = np.concatenate(quads)  # (n, 4, 3) lattice points
    owner = np.repeat(np.concatenate(owners), 4, axis=0)  # the voxel of each corner's face
    lattice = corners.reshape(-1, 3)
    # voxels that meet only along an edge or at a corner keep their own copies of it: a
    # corner's vertex is shared by the faces of the voxels joined face to face among the
    # eight about that lattice point (_CORNER_PIECES), so every edge bounds two faces
    around = (lattice[:, None, :] - 1 + _CUBE[None]).reshape(-1, 3)
    pattern = occ[tuple(around.T)].reshape(-1, 8) @ (1 << np.arange(8))
    d = owner - (lattice - 1)
    piece = _CORNER_PIECES[pattern, d[:, 0] * 4 + d[:, 1] * 2 + d[:, 2]]
    uniq, inverse = np.unique(np.column_stack([lattice, piece]), axis=0, return_inverse=True)
    uniq = uniq[:, :3]
    quad = inverse.reshape(-1, 4)
    faces = np.concatenate([quad[:, [0, 1, 2]], quad[:, [0, 2, 3]]])
    vertices = (uniq + lo - 0.5) * voxel_mm
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    if smoothing > 0:
        trimesh.smoothing.filter_taubin(mesh, lamb=0.5, nu=0.53, iterations=int(smoothing))
    return mesh


def posed_mesh(mesh: trimesh.Trimesh, pose: Pose) -> trimesh.Trimesh:
    """A body-coordinate mesh (mm from the centroid) at a frame's pose, lab frame (mm):
    ``X = position + R · x_b``."""
    return trimesh.Trimesh(np.asarray(mesh.vertices) @ pose.rotation.T + pose.position,
                           mesh.faces, process=False)


def schematic_body_mesh(body_length_mm: float = Morphology().body_length_mm,
                        subdivisions: int = 2) -> trimesh.Trimesh:
    """The default morphology's head, thorax and abdomen ellipsoids scaled to
    ``body_length_mm`` (body coordinates, mm): an assumed body, not the movie's."""
    from .sim.flymodel import FlyModel

    fly = FlyModel(Morphology(body_length_mm=body_length_mm), legs=False, pin=False,
                   subdivisions=subdivisions)
    m = fly.body_mesh
    return trimesh.Trimesh(m.vertices, m.faces, process=False)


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


def fly_scene(pose: Pose, model: WingModel, body: trimesh.Trimesh, *,
              hull: tuple | None = None) -> dict[str, trimesh.Trimesh]:
    """The posed fly's parts: ``body``, the measured wings, and the ``hull`` if given.

    Parameters
    ----------
    pose : pipeline.fitted.Pose
        A measured frame.
    model : pipeline.fitted.WingModel
    body : trimesh.Trimesh
        The body in body coordinates (mm from the centroid): :func:`template_surface` of the
        movie's template, or :func:`schematic_body_mesh`.
    hull : (points, label, voxel_mm), optional
        :func:`read_hull`.

    Returns
    -------
    dict of str to trimesh.Trimesh
        Lab frame, mm, coloured (:data:`COLOURS`).
    """
    parts = {"body": posed_mesh(body, pose)}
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
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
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


def mesh_file_name(frame: int, suffix: str = ".glb") -> str:
    """The default file name of a frame's mesh: ``frame_NNNNNN.glb`` (six digits), and
    ``frame_mNNNNNN.glb`` for a negative frame (``m`` for minus: frame −5 of a ``.cine``
    triggered late is ``frame_m000005.glb``), so that names sort and never hold a ``-``."""
    frame = int(frame)
    return f"frame_{'m' if frame < 0 else ''}{abs(frame):06d}{suffix}"


def write_mesh(out_dir: str | os.PathLike, frame: int, path: str | os.PathLike | None = None,
               *, hull: bool = False, units: str = "mm", schematic_body: bool = False,
               body_length_mm: float | None = None, movie: str | os.PathLike | None = None,
               calibration: str | os.PathLike | None = None) -> MeshResult:
    """Export frame ``frame`` of a processed movie as ``.glb`` or ``.ply``.

    Parameters
    ----------
    out_dir : path-like
        ``OUT/MOVIE``.
    frame : int
        A ``frame`` number of its ``kinematics.csv``.
    path : path-like, optional
        The file (its suffix chooses the format); default ``OUT/MOVIE/frame_NNNNNN.glb``
        (:func:`mesh_file_name`; replaced with the rest of ``OUT/MOVIE`` when ``hullrec
        process`` redoes the movie).
    hull : bool
        Add the frame's voxels from ``OUT/MOVIE/hull/``.
    units : {"mm", "m"}
        Unit of the coordinates written.
    schematic_body : bool
        The default morphology's ellipsoids as the body instead of the movie's measured body.
    body_length_mm : float, optional
        Length of the schematic body (only with ``schematic_body``; default 2.4 mm).
    movie, calibration : path-like, optional
        The movie directory and calibration (default: those ``reconstruction.json`` names),
        read only to measure the body template again when ``OUT/MOVIE/body_template.npz`` is
        not there (outputs made before it was saved).

    Raises
    ------
    InputError
        Unreadable outputs, a frame not in the table or not measured, no hull saved, an
        unknown format or unit; no body template saved and no movie to measure it from, an
        unreadable or empty template; ``body_length_mm`` without ``schematic_body``.
    """
    from calibration.io import atomic_write_bytes

    from .source import movie_body_template

    if body_length_mm is not None and not schematic_body:
        raise InputError("a body length applies to the schematic body only (--schematic-body)")
    fitted = read_fitted_movie(out_dir)
    out = fitted.path
    dest = Path(path) if path is not None else out / mesh_file_name(frame)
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
    if schematic_body:
        length = body_length_mm or Morphology().body_length_mm
        body = schematic_body_mesh(length)
        body_meta = {"body": "schematic", "body_length_mm": float(length)}
    else:
        template = movie_body_template(fitted, movie, calibration)
        body = template_surface(template.points, template.voxel_mm)
        log.info("%s: body from a template of %d voxels of %g mm (%s)", fitted.name,
                 len(template.points), template.voxel_mm, template.source)
        body_meta = {"body": "measured", "body_voxels": len(template.points),
                     "voxel_mm": float(template.voxel_mm)}
    parts = fly_scene(pose, fitted.model, body, hull=voxels)
    k = UNITS[units]
    for mesh in parts.values():
        mesh.apply_scale(k)
    meta = {"generator": "hullrec export-mesh", "movie": fitted.name, "frame": int(frame),
            "units": units, "frame_of_reference": "lab, gravity-aligned, z up",
            "parts": list(parts), **body_meta}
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
    return MeshResult(path=dest, frame=int(frame), parts=tuple(parts), units=units,
                      body=body_meta["body"])
