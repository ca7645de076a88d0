"""The family of flies, rigs and footage (``hullrec generate --vary``): draws within their
ranges, reproducible, exact truth for every drawn shape, rigs that keep the fly in view."""

import json
import math
from dataclasses import asdict
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from calibration import decompose, project
from pipeline.cli import cli
from pipeline.errors import InputError
from pipeline.sim.family import RANGES, draw_variation, fit_background
from pipeline.sim.generate import GenerateOptions, generate_movie, read_backgrounds

DRAWS = [draw_variation(s) for s in range(24)]


def _within(value, key):
    lo, hi = RANGES[key]
    return lo - 1e-9 <= value <= hi + 1e-9


def test_draws_are_reproducible_and_differ():
    assert draw_variation(3).to_dict() == draw_variation(3).to_dict()
    assert draw_variation(3).to_dict() != draw_variation(4).to_dict()
    json.dumps(draw_variation(3).to_dict())  # plain values for truth.json


def test_draws_stay_in_their_ranges_and_span_them():
    m = [d.morphology for d in DRAWS]
    for key, attr in (("body_length_mm", "body_length_mm"), ("wing_span_mm", "wing_span_mm"),
                      ("leading_edge_fraction", "leading_edge_fraction"),
                      ("pin_lean_deg", "pin_tilt_deg"), ("pin_length_mm", "pin_length_mm"),
                      ("pin_diameter_mm", "pin_diameter_mm")):
        values = [getattr(x, attr) for x in m]
        assert all(_within(v, key) for v in values), key
        lo, hi = RANGES[key]
        assert np.ptp(values) > 0.6 * (hi - lo), key  # 24 draws cover most of the range
    assert 0 < sum(d.pin for d in DRAWS) < len(DRAWS)
    assert {len(d.shape.legs) for d in DRAWS} >= {0, 6}
    for d in DRAWS:
        for c in d.cameras:
            assert c.tilt_deg <= 10.0 + 1e-9
            assert all(_within(v, "principal_px") for v in c.principal_offset_px)
            assert _within(c.focal_px, "focal_px") and _within(c.mm_per_px, "mm_per_px")
            assert all(_within(v, "image_px") and v % 2 == 0 for v in c.size)
        o = d.optics
        assert _within(o.wing_transmission, "wing_transmission")
        assert _within(o.flicker, "flicker")


@pytest.mark.parametrize("seed", [0, 17])
def test_a_drawn_fly_keeps_its_truth_exact(seed):
    """The drawn body's long principal axis is x_b and its centroid the state position."""
    model = draw_variation(seed).model()
    length = model.morphology.body_length_mm
    step = length / 150
    x = np.arange(-0.7 * length, 0.7 * length, step)
    yz = np.arange(-0.45 * length, 0.45 * length, step)
    g = np.stack(np.meshgrid(x, yz, yz, indexing="ij"), -1).reshape(-1, 3)
    p = g[model.inside_body(g)]
    assert np.linalg.norm(p.mean(0)) < 0.01 * length
    q = p - p.mean(0)
    _, v = np.linalg.eigh(q.T @ q)
    assert np.degrees(np.arccos(abs(v[0, 2]))) < 0.2
    assert np.ptp(p[:, 0]) == pytest.approx(length, abs=2 * step)
    # hinges on the thorax, anterior and dorsal of the centroid, mirror images
    left, right = model.hinge_body("left"), model.hinge_body("right")
    assert left[0] > 0 and left[2] > 0 and left[1] == -right[1]
    assert model.inside_body((0.7 * left)[None])[0]


def test_the_planform_is_the_drawn_one():
    d = draw_variation(2)
    model = d.model()
    a, b = d.shape.wing_exponents
    v = model._wing[0]
    n = len(v) // 2
    chord = v[:n, 1] - v[n:, 1]
    assert chord.max() == pytest.approx(d.morphology.wing_chord_mm, rel=0.02)
    # the widest chord where x^a (1 - x)^b peaks
    assert v[np.argmax(chord), 0] / d.morphology.wing_span_mm == pytest.approx(a / (a + b),
                                                                               abs=0.05)
    lead = v[:n, 1][np.argmax(chord)] / chord.max()
    assert lead == pytest.approx(d.morphology.leading_edge_fraction, abs=1e-9)


@pytest.mark.parametrize("seed", [1, 8])
def test_the_rig_keeps_the_path_in_view(seed):
    d = draw_variation(seed)
    extent = 12.0
    rig = d.rig(extent)
    # the path's extreme points, and the fly's reach (wings, pin) around them
    corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]) * \
        (extent / 2 + 3.0) / np.sqrt(3)
    for cam, uv in zip(rig.cameras, project(rig.dlt, corners), strict=True):
        assert np.all(uv >= -1) and np.all(uv[:, 0] <= cam.width) and \
            np.all(uv[:, 1] <= cam.height), cam.name
        pin = decompose(cam.dlt)
        ideal = {"xy": [0, 0, -1], "xz": [0, 1, 0], "yz": [-1, 0, 0]}[cam.name]
        tilt = math.degrees(math.acos(np.clip(pin.R[2] @ ideal, -1, 1)))
        assert tilt <= 10.0 + 1e-6


def test_backgrounds_are_cropped_turned_or_enlarged(rng):
    img = rng.uniform(0, 255, (50, 80)).astype(np.float32)
    a = fit_background(img, (40, 30), (0.0, 0.0, 0))
    np.testing.assert_array_equal(a, img[:30, :40])
    b = fit_background(img, (30, 40), (1.0, 1.0, 1))
    np.testing.assert_array_equal(b, np.rot90(img)[-40:, -30:])
    c = fit_background(img, (200, 100), (0.5, 0.5, 0))
    assert c.shape == (100, 200)


def test_read_backgrounds_names_the_problem(tmp_path):
    (tmp_path / "bg").mkdir()
    for k in range(2):
        cv2.imwrite(str(tmp_path / "bg" / f"c{k}.png"), np.full((20, 30), 200, np.uint8))
    with pytest.raises(InputError, match="2 background images, need one per camera"):
        read_backgrounds(tmp_path / "bg")
    cv2.imwrite(str(tmp_path / "bg" / "c2.png"), np.full((20, 30, 3), 100, np.uint8))
    (tmp_path / "bg" / "c3.png").write_bytes(b"not an image")
    with pytest.raises(InputError, match=r"c3\.png: not a readable image"):
        read_backgrounds(tmp_path / "bg", n=4)
    (tmp_path / "bg" / "c3.png").unlink()
    imgs = read_backgrounds(tmp_path / "bg")
    assert [i.shape for i in imgs] == [(20, 30)] * 3 and imgs[2].max() == 100


def test_generate_vary_records_the_draw(tmp_path):
    bgs = read_backgrounds(Path(__file__).resolve().parents[2] / "sample_data" / "backgrounds")
    out = generate_movie(tmp_path / "m", GenerateOptions(
        scenario="hover", frames=3, seed=2, vary=6, pin=False, movie_format="png",
        backgrounds=bgs), progress=False)
    info = json.loads((out / "truth.json").read_text())
    d = draw_variation(6)
    assert info["variation"]["seed"] == 6
    assert info["variation"]["shape"] == json.loads(json.dumps(d.shape.to_dict()))
    assert info["fly_model"]["pin"] is False and info["real_backgrounds"] is True
    assert info["optics"] == json.loads(json.dumps(asdict(d.optics)))
    assert info["scenario"]["yaw_deg"] == pytest.approx(d.heading_deg)
    for cam, drawn in zip(info["cameras"], d.cameras, strict=True):
        assert cam["width"] >= drawn.size[0] and cam["height"] >= drawn.size[1]
        frame = cv2.imread(str(out / cam["name"] / "000000.png"), cv2.IMREAD_UNCHANGED)
        assert frame.shape == (cam["height"], cam["width"])


def test_vary_refuses_the_options_it_draws(tmp_path):
    res = CliRunner().invoke(cli, ["generate", str(tmp_path / "m"), "--vary", "3",
                                   "--image-size", "256x256"])
    assert res.exit_code != 0 and "cannot be combined with --vary" in res.output
    res = CliRunner().invoke(cli, ["generate", str(tmp_path / "m"), "--image-size", "255x256"])
    assert res.exit_code == 1 and "even width and height" in res.output
