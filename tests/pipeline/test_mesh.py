"""``hullrec export-mesh``: the exported wing tip is where the angles put it (exact geometry,
computed here from the convention's formulas), in both formats and units; the hull; errors."""

import json
import math

import numpy as np
import pandas as pd
import pytest
import trimesh
from click.testing import CliRunner
from scipy.spatial.transform import Rotation

from hullrec.config import ReconstructionConfig
from pipeline.cli import cli
from pipeline.errors import InputError
from pipeline.mesh import write_mesh
from pipeline.tables import KINEMATICS_COLUMNS

HINGES = {"left": [0.55, 0.25, 0.49], "right": [0.55, -0.25, 0.49]}
SPAN = 2.3  # recorded median span (mm); the model's is tip_extension times it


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
    return out, table


def _expected(row: pd.Series, side: str):
    """Hinge and tip in the lab frame from docs/conventions.md: R_body = Rz(yaw) Ry(-pitch)
    Rx(roll), R_sp = R_body Ry(45°), left span s = (cos θ cos φ, cos θ sin φ, sin θ) in
    (f, y_b, n), the right wing mirrored in y_b."""
    yaw, pitch, roll = np.radians([row.body_yaw_deg, row.body_pitch_deg, row.body_roll_deg])
    r_body = Rotation.from_euler("ZYX", [yaw, -pitch, roll]).as_matrix()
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
    body = scene.geometry["body"].vertices
    np.testing.assert_allclose(np.ptp(body @ _body_axis(row), axis=0), 2.4, atol=0.01)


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
