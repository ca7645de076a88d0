"""``hullrec export-mesh``: the exported wing tip is where the angles put it and the exported
body is the movie's body template at the frame's pose (exact geometry, computed here from the
convention's formulas), in both formats and units; the template's surface; the body measured
again for outputs made without a saved template; the schematic body on request; the hull;
errors."""

import json
import logging
import math
import shutil

import numpy as np
import pandas as pd
import pytest
import trimesh
from click.testing import CliRunner
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from hullrec.config import ReconstructionConfig
from pipeline import process
from pipeline.cli import cli
from pipeline.errors import InputError
from pipeline.fitted import TEMPLATE_FILE, BodyTemplate, write_body_template
from pipeline.mesh import template_surface, write_mesh
from pipeline.tables import KINEMATICS_COLUMNS

HINGES = {"left": [0.55, 0.25, 0.49], "right": [0.55, -0.25, 0.49]}
SPAN = 2.3  # recorded median span (mm); the model's is tip_extension times it
VOXEL = 0.05
#: Semi-axes of the synthetic body (mm): along x_b, y_b, z_b.
AXES = (1.2, 0.4, 0.35)


def _ellipsoid(bump: bool = False) -> np.ndarray:
    """Voxel centres (body coordinates, mm) of an ellipsoid of semi-axes ``AXES`` on the
    lattice through the origin: symmetric about every body plane, so its centroid is the
    origin and its principal axes are ``x_b, y_b, z_b`` exactly. With ``bump``, a ball of
    0.2 mm at (0.8, 0.25, 0.3) too: no symmetry left, so a mirrored or turned body shows."""
    g = np.mgrid[-30:31, -12:13, -12:13].reshape(3, -1).T * VOXEL
    keep = ((g / np.array(AXES)) ** 2).sum(axis=1) <= 1
    if bump:
        keep |= np.linalg.norm(g - [0.8, 0.25, 0.3], axis=1) <= 0.2
    return g[keep]


def _surface_distance(p: np.ndarray, centres: np.ndarray, v: float) -> np.ndarray:
    """Distance of points to the surface of the solid made of the voxel cubes (side ``v``)
    centred on ``centres``: to the nearest empty cube for a point inside, to the nearest
    full cube for one outside."""
    k = np.rint(centres / v).astype(np.int64)
    full = set(map(tuple, k))
    off = np.array(np.meshgrid(*[[-1, 0, 1]] * 3, indexing="ij")).reshape(3, -1).T
    ring = np.unique((k[:, None] + off[None]).reshape(-1, 3), axis=0)
    empty = np.array([q for q in ring if tuple(q) not in full])
    inside = np.array([tuple(q) in full for q in np.rint(p / v).astype(np.int64)])
    d = np.empty(len(p))
    for where, cells in ((inside, empty), (~inside, k)):
        if where.any():
            _, idx = cKDTree(cells * v).query(p[where], k=8)
            gap = np.abs(p[where][:, None] - cells[idx] * v) - v / 2
            d[where] = np.linalg.norm(np.maximum(gap, 0), axis=2).min(axis=1)
    return d


@pytest.fixture
def outputs(tmp_path):
    """A processed movie's outputs, written by hand: frames 10, 11 (measured), 12 (not)."""
    out = tmp_path / "out" / "fly"
    out.mkdir(parents=True)
    rows = [
        [10, 0.0, 1.0, -2.0, 3.0, 30.0, 40.0, 10.0, 60.0, 15.0, 120.0, -20.0, -5.0, 70.0],
        [11, 0.1, 1.1, -2.0, 3.0, -150.0, -20.0, 5.0, 90.0, 0.0, 90.0, 90.0, 0.0, 90.0],
        [12, 0.2, *[math.nan] * 12],
    ]
    table = pd.DataFrame(rows, columns=list(KINEMATICS_COLUMNS))
    table["status"] = ["ok", "ok", "no-fly"]
    table["body_quality"] = ["measured", "measured", "missing"]
    table.to_csv(out / "kinematics.csv", index=False)
    info = {"cameras": ["xy", "xz", "yz"], "hinges_body_mm": HINGES,
            "wing_span_mm": {"left": SPAN, "right": SPAN},
            "settings": ReconstructionConfig().to_dict()}
    (out / "reconstruction.json").write_text(json.dumps(info))
    write_body_template(out / TEMPLATE_FILE, BodyTemplate(_ellipsoid(), VOXEL))
    return out, table


def _r_body(row: pd.Series) -> np.ndarray:
    """R_body = Rz(yaw) Ry(-pitch) Rx(roll) (docs/conventions.md), columns x_b, y_b, z_b."""
    yaw, pitch, roll = np.radians([row.body_yaw_deg, row.body_pitch_deg, row.body_roll_deg])
    return Rotation.from_euler("ZYX", [yaw, -pitch, roll]).as_matrix()


def _expected(row: pd.Series, side: str):
    """Hinge and tip in the lab frame from docs/conventions.md: R_body = Rz(yaw) Ry(-pitch)
    Rx(roll), R_sp = R_body Ry(45°), left span s = (cos θ cos φ, cos θ sin φ, sin θ) in
    (f, y_b, n), the right wing mirrored in y_b."""
    r_body = _r_body(row)
    r_sp = r_body @ Rotation.from_euler("Y", 45, degrees=True).as_matrix()
    phi, theta = np.radians([row[f"{side}_stroke_deg"], row[f"{side}_deviation_deg"]])
    s = np.array([math.cos(theta) * math.cos(phi), math.cos(theta) * math.sin(phi),
                  math.sin(theta)])
    if side == "right":
        s[1] = -s[1]
    pos = np.array([row.x_mm, row.y_mm, row.z_mm])
    hinge = pos + r_body @ np.array(HINGES[side])
    return hinge, hinge + ReconstructionConfig().tip_extension * SPAN * (r_sp @ s)


def _tip(vertices: np.ndarray, hinge: np.ndarray) -> np.ndarray:
    return vertices[np.argmax(np.linalg.norm(vertices - hinge, axis=1))]


def _node(scene: trimesh.Scene, name: str) -> trimesh.Trimesh:
    """A part of a loaded scene with its node's transform applied."""
    mesh = scene.geometry[name].copy()
    mesh.apply_transform(scene.graph.get(name)[0])
    return mesh


@pytest.mark.parametrize("frame", [10, 11])
def test_glb_wing_tips_are_where_the_angles_say(outputs, tmp_path, frame):
    out, table = outputs
    res = write_mesh(out, frame, tmp_path / "f.glb")
    assert res.parts == ("body", "left_wing", "right_wing")
    scene = trimesh.load(tmp_path / "f.glb")
    assert scene.metadata["units"] == "mm" and scene.metadata["frame"] == frame
    row = table.set_index("frame").loc[frame]
    for side in ("left", "right"):
        mesh = scene.geometry[f"{side}_wing"]
        v = scene.graph.get(f"{side}_wing")[0][:3, :3] @ mesh.vertices.T  # node transform
        v = v.T + scene.graph.get(f"{side}_wing")[0][:3, 3]
        hinge, tip = _expected(row, side)
        assert np.min(np.linalg.norm(v - hinge, axis=1)) < 1e-5  # float32 in the file
        np.testing.assert_allclose(_tip(v, hinge), tip, atol=1e-5)
        # flat: every vertex in the plane of span and chord
        centred = v - v.mean(axis=0)
        assert np.linalg.svd(centred, compute_uv=False)[2] < 1e-5
    assert scene.metadata["body"] == "measured" and scene.metadata["voxel_mm"] == VOXEL


def _body_axis(row) -> np.ndarray:
    yaw, pitch = np.radians([row.body_yaw_deg, row.body_pitch_deg])
    return np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw),
                     math.sin(pitch)])


def test_ply_in_metres_with_the_hull(outputs, tmp_path):
    out, table = outputs
    (out / "hull").mkdir()
    pts = np.array([[1.0, -2.0, 3.0], [1.05, -2.0, 3.0], [1.0, -1.95, 3.2]], np.float32)
    np.savez_compressed(out / "hull" / "000000.npz", points=pts,
                        label=np.array([1, 0, 2], np.uint8), voxel_mm=0.05)
    res = write_mesh(out, 10, tmp_path / "f.ply", hull=True, units="m")
    assert res.parts == ("body", "left_wing", "right_wing", "hull") and res.units == "m"
    head = (tmp_path / "f.ply").read_bytes().split(b"end_header")[0].decode()
    assert 'comment units "m"' in head and "comment frame 10" in head
    mesh = trimesh.load(tmp_path / "f.ply", process=False)
    row = table.set_index("frame").loc[10]
    for side in ("left", "right"):
        _, tip = _expected(row, side)
        near = mesh.vertices[np.linalg.norm(mesh.vertices - tip / 1000, axis=1) < 1e-8]
        assert len(near) == 2  # the tip (where both edges end), in metres
    # each voxel a cube of the voxel size about its centre (the last 3 × 8 vertices)
    cubes = mesh.vertices[-24:].reshape(3, 8, 3) * 1000
    np.testing.assert_allclose(cubes.mean(axis=1), pts, atol=1e-4)
    np.testing.assert_allclose(np.ptp(cubes, axis=1), 0.05, atol=1e-4)


def test_errors_name_the_file_and_the_problem(outputs, tmp_path):
    out, _ = outputs
    with pytest.raises(InputError, match="frame 12 was not measured"):
        write_mesh(out, 12)
    with pytest.raises(InputError, match=r"no frame 99 \(frames 10..12\)"):
        write_mesh(out, 99)
    with pytest.raises(InputError, match="no hull saved for this frame"):
        write_mesh(out, 11, hull=True)
    with pytest.raises(InputError, match="unknown mesh format"):
        write_mesh(out, 11, tmp_path / "f.obj")
    r = CliRunner().invoke(cli, ["export-mesh", str(out), "--frame", "12"])
    assert r.exit_code == 1 and "not measured (status no-fly, body_quality missing)" in r.output
    r = CliRunner().invoke(cli, ["export-mesh", str(out), "--frame", "11"])
    assert r.exit_code == 0, r.output
    assert (out / "frame_000011.glb").is_file()
    assert "body, left_wing, right_wing; mm" in r.output


def test_default_names_of_negative_frames(outputs):
    """Frames before a .cine's trigger: ``frame_mNNNNNN.glb`` (m for minus), never a
    ``-`` in the name; ``--help`` says the name and that reprocessing deletes it."""
    from pipeline.mesh import mesh_file_name

    assert mesh_file_name(121) == "frame_000121.glb"
    assert mesh_file_name(0) == "frame_000000.glb"
    assert mesh_file_name(-5) == "frame_m000005.glb"
    assert mesh_file_name(-5, ".ply") == "frame_m000005.ply"
    out, table = outputs
    table["frame"] = [-6, -5, -4]
    table.to_csv(out / "kinematics.csv", index=False)
    r = CliRunner().invoke(cli, ["export-mesh", str(out), "--frame", "-5"])
    assert r.exit_code == 0, r.output
    assert [p.name for p in out.glob("frame_*")] == ["frame_m000005.glb"]
    r = CliRunner().invoke(cli, ["export-mesh", "--help"])
    assert "frame_mNNNNNN.glb" in r.output and "--overwrite" in r.output


def test_the_template_surface_is_closed_and_on_the_voxels():
    """The voxels' outer faces: closed, wound outward, exactly the voxels' volume, every
    vertex on the voxel solid's surface; smoothed, every vertex within half a voxel of it
    (within a voxel where voxels meeting along an edge were joined) and the volume kept within
    1 %; a cavity filled."""
    pts = _ellipsoid()
    raw = template_surface(pts, VOXEL, smoothing=0)
    assert raw.is_watertight and raw.is_winding_consistent
    assert raw.volume == pytest.approx(len(pts) * VOXEL ** 3, rel=1e-9)  # > 0: outward
    assert _surface_distance(np.asarray(raw.vertices), pts, VOXEL).max() < 1e-12
    # (the bump meets the ellipsoid along a few edges: the voxels beside them are filled)
    for pts, within in ((_ellipsoid(), 0.5 * VOXEL), (_ellipsoid(bump=True), VOXEL)):
        raw = template_surface(pts, VOXEL, smoothing=0)
        mesh = template_surface(pts, VOXEL)
        d = _surface_distance(np.asarray(mesh.vertices), pts, VOXEL)
        assert d.max() < within
        assert np.median(d) > 0.05 * VOXEL  # smoothed: the corners moved
        assert mesh.volume == pytest.approx(raw.volume, rel=0.01)
    cube = np.mgrid[0:5, 0:5, 0:5].reshape(3, -1).T
    hollow = cube[~np.all(cube == 2, axis=1)] * VOXEL  # the centre voxel empty
    shell = template_surface(hollow, VOXEL, smoothing=0)
    assert len(shell.faces) == 6 * 25 * 2 and shell.volume == pytest.approx(125 * VOXEL ** 3)
    assert len(template_surface(np.empty((0, 3)), VOXEL).faces) == 0


def test_voxels_meeting_at_an_edge_or_a_corner_give_a_closed_surface(rng):
    """Every edge of the surface bounds two faces: two voxels along an edge are joined into a
    2 × 2 block; two at a corner keep their own corners; random voxel sets all close."""
    edge = template_surface(np.array([[0, 0, 0], [1, 1, 0]]) * VOXEL, VOXEL, smoothing=0)
    assert edge.is_watertight and edge.volume == pytest.approx(4 * VOXEL ** 3)
    corner = template_surface(np.array([[0, 0, 0], [1, 1, 1]]) * VOXEL, VOXEL, smoothing=0)
    assert corner.is_watertight and corner.volume == pytest.approx(2 * VOXEL ** 3)
    assert len(corner.vertices) == 16
    for _ in range(40):
        pts = np.argwhere(rng.random((6, 6, 6)) < rng.uniform(0.1, 0.6)) * VOXEL
        mesh = template_surface(pts, VOXEL, smoothing=0)
        assert mesh.is_watertight and mesh.is_winding_consistent
        assert mesh.volume >= len(pts) * VOXEL ** 3 - 1e-12
        assert template_surface(pts, VOXEL).is_watertight


@pytest.mark.parametrize("frame", [10, 11])
def test_the_exported_body_is_the_template_at_the_pose(outputs, tmp_path, frame):
    """Mapped back into body coordinates by the convention's formulas, every body vertex lies
    within half a voxel of the template's surface; the symmetric template's centroid is the
    frame's position and its long axis the body axis."""
    out, table = outputs
    write_mesh(out, frame, tmp_path / "f.glb")
    body = _node(trimesh.load(tmp_path / "f.glb"), "body")
    row = table.set_index("frame").loc[frame]
    pos = np.array([row.x_mm, row.y_mm, row.z_mm])
    local = (body.vertices - pos) @ _r_body(row)
    assert _surface_distance(local, _ellipsoid(), VOXEL).max() < 0.5 * VOXEL + 1e-5
    np.testing.assert_allclose(np.ptp(local, axis=0), 2 * np.array(AXES), atol=VOXEL)
    np.testing.assert_allclose(body.center_mass, pos, atol=1e-5)
    long_axis = body.principal_inertia_vectors[np.argmin(body.principal_inertia_components)]
    assert abs(long_axis @ _body_axis(row)) > 1 - 1e-6


def test_an_asymmetric_body_in_metres_is_neither_mirrored_nor_turned(outputs, tmp_path):
    out, table = outputs
    pts = _ellipsoid(bump=True)
    write_body_template(out / TEMPLATE_FILE, BodyTemplate(pts, VOXEL))
    write_mesh(out, 11, tmp_path / "f.ply", units="m")
    mesh = trimesh.load(tmp_path / "f.ply", process=False)
    n = len(template_surface(pts, VOXEL).vertices)  # the body's vertices come first
    row = table.set_index("frame").loc[11]
    local = (mesh.vertices[:n] * 1000 - [row.x_mm, row.y_mm, row.z_mm]) @ _r_body(row)
    assert _surface_distance(local, pts, VOXEL).max() < VOXEL
    for flip in ([1, -1, 1], [1, 1, -1], [-1, 1, 1]):  # a mirror image would not fit
        assert _surface_distance(local * flip, pts, VOXEL).max() > 2 * VOXEL


def test_the_schematic_body_only_on_request(outputs, tmp_path):
    """``--schematic-body``: the default morphology's ellipsoids (of ``--body-length``), even
    without a template; a body length without it is refused."""
    out, table = outputs
    (out / TEMPLATE_FILE).unlink()
    res = write_mesh(out, 10, tmp_path / "s.glb", schematic_body=True, body_length_mm=3.0)
    assert res.body == "schematic"
    scene = trimesh.load(tmp_path / "s.glb")
    assert scene.metadata["body"] == "schematic" and scene.metadata["body_length_mm"] == 3.0
    row = table.set_index("frame").loc[10]
    body = _node(scene, "body").vertices
    np.testing.assert_allclose(np.ptp(body @ _body_axis(row), axis=0), 3.0, atol=0.01)
    with pytest.raises(InputError, match=r"schematic body only \(--schematic-body\)"):
        write_mesh(out, 10, body_length_mm=3.0)
    r = CliRunner().invoke(cli, ["export-mesh", str(out), "--frame", "10", "--schematic-body",
                                 "-o", str(tmp_path / "c.ply")])
    assert r.exit_code == 0, r.output
    assert "mm; schematic body)" in r.output


def test_a_body_that_cannot_be_had_is_a_clear_error(outputs, tmp_path):
    """No template and no movie to measure it from; a damaged or an empty template: one
    line naming the file and the problem, and nothing written."""
    out, _ = outputs
    (out / TEMPLATE_FILE).unlink()
    with pytest.raises(InputError, match=r"fly: no body_template\.npz to take the body from, "
                                         r"and no movie to measure it again \(.*names no movie"
                                         r".*--schematic-body"):
        write_mesh(out, 10)
    info = json.loads((out / "reconstruction.json").read_text())
    info["movie"] = str(tmp_path / "gone")
    (out / "reconstruction.json").write_text(json.dumps(info))
    r = CliRunner().invoke(cli, ["export-mesh", str(out), "--frame", "10"])
    assert r.exit_code == 1 and "Traceback" not in r.output
    assert "gone: the movie of" in r.output and "--schematic-body" in r.output
    (out / TEMPLATE_FILE).write_bytes(b"PK\x03\x04 not a zip file")
    with pytest.raises(InputError, match=r"body_template\.npz: unreadable body template"):
        write_mesh(out, 10)
    write_body_template(out / TEMPLATE_FILE, BodyTemplate(np.empty((0, 3)), VOXEL))
    with pytest.raises(InputError, match=r"body_template\.npz: the body template is empty"):
        write_mesh(out, 10)
    assert not (out / "frame_000010.glb").exists()


def test_outputs_without_a_template_measure_the_body_again(truth_outputs, tmp_path,
                                                           monkeypatch, caplog):
    """Outputs made before ``body_template.npz``: the body measured again from the movie's
    own voxels (4 frames here instead of 48, for speed), with a warning; the rendered fly
    (2.4 mm long) at the true pose."""
    monkeypatch.setattr(process, "TEMPLATE_FRAMES", 4)
    out, _ = truth_outputs
    copy = tmp_path / "out" / "movie"
    shutil.copytree(out, copy, ignore=shutil.ignore_patterns("overlay*"))
    assert not (copy / TEMPLATE_FILE).exists()
    table = pd.read_csv(copy / "kinematics.csv")
    frame = int(table.frame[3])
    with caplog.at_level(logging.WARNING, logger="pipeline.source"):
        res = write_mesh(copy, frame, tmp_path / "f.glb")
    assert "no body_template.npz (outputs made before it was saved); measuring the body " \
           "template again from" in caplog.text
    assert res.body == "measured"
    scene = trimesh.load(tmp_path / "f.glb")
    assert scene.metadata["body_voxels"] > 100
    row = table.iloc[3]
    pos = np.array([row.x_mm, row.y_mm, row.z_mm])
    local = (_node(scene, "body").vertices - pos) @ _r_body(row)
    length = np.ptp(local[:, 0])
    assert 2.2 < length < 2.4 + 4 * VOXEL, length
    assert np.abs(local.mean(axis=0)).max() < 0.2, local.mean(axis=0)


@pytest.mark.slow
def test_the_body_measured_again_is_the_saved_one(sample_outputs):
    """On the processed sample, the template measured again from the movie (as for outputs
    without ``body_template.npz``) is the one ``hullrec process`` saved, voxel for voxel."""
    from pipeline.fitted import read_body_template, read_fitted_movie
    from pipeline.source import measure_body_template, open_source, source_reconstructor

    fitted = read_fitted_movie(sample_outputs.movie)
    saved = read_body_template(fitted.path / TEMPLATE_FILE)
    with open_source(fitted) as src:
        again = measure_body_template(src, source_reconstructor(fitted, src), fitted.table)
    keys = [set(map(tuple, np.rint(t.points / t.voxel_mm).astype(int))) for t in (saved, again)]
    assert len(keys[0] ^ keys[1]) <= 0.02 * len(keys[0] | keys[1])
