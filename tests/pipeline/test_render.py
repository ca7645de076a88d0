"""The renderer draws geometry where the DLT cameras project it."""

import numpy as np
import pytest
import trimesh

from calibration import project
from pipeline.sim.flymodel import PosedPart
from pipeline.sim.render import Optics, Renderer

CLEAN = Optics(exposure_us=0.0, read_noise=0.0, shot_noise=0.0, gradient=0.0)


def _darkness(renderer, parts):
    """1 - transmission per camera (exact floats, before the background and the noise)."""
    return [1.0 - t for t in renderer.transmission(parts)]


def test_sphere_centroid_lands_on_its_projection(rig, rng):
    sphere = np.asarray(trimesh.creation.icosphere(subdivisions=4).vertices) * 0.15
    r = Renderer(rig, replace_optics(body_transmission=0.0), seed=1)
    for _ in range(5):
        centre = rng.uniform(-3, 3, 3)
        for k, dark in enumerate(_darkness(r, [{"body": PosedPart((sphere + centre,))}])):
            v, u = np.mgrid[0:dark.shape[0], 0:dark.shape[1]]
            w = dark
            c = np.array([np.sum(w * u), np.sum(w * v)]) / np.sum(w)
            expected = project(rig.cameras[k].dlt, centre[None])[0]
            assert np.linalg.norm(c - expected) < 0.2  # px


def replace_optics(**kw):
    from dataclasses import replace

    return replace(CLEAN, **kw)


def test_polygon_area_matches_projected_geometry(rig, rng):
    """A 1.5 x 1 mm flat rectangle: covered area = exact area of its projected quadrilateral."""
    r = Renderer(rig, replace_optics(wing_transmission=0.0), seed=2)
    for _ in range(3):
        rot = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        corners = np.array([[-0.75, -0.5, 0], [0.75, -0.5, 0], [0.75, 0.5, 0], [-0.75, 0.5, 0]])
        corners = corners @ rot.T + rng.uniform(-2, 2, 3)
        for k, dark in enumerate(_darkness(r, [{"left": PosedPart((corners,))}])):
            q = project(rig.cameras[k].dlt, corners)
            x, y = q[:, 0], q[:, 1]
            exact = 0.5 * abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1)))
            if exact < 20:
                continue  # seen edge-on
            assert dark.sum() == pytest.approx(exact, rel=0.01)


def test_transmission_and_noise_are_seeded(rig):
    sphere = np.asarray(trimesh.creation.icosphere(subdivisions=3).vertices) * 0.3
    parts = [{"body": PosedPart((sphere,))}]
    a = Renderer(rig, Optics(), seed=5).render(parts)
    b = Renderer(rig, Optics(), seed=5).render(parts)
    c = Renderer(rig, Optics(), seed=6).render(parts)
    for x, y, z in zip(a, b, c, strict=True):
        np.testing.assert_array_equal(x, y)
        assert not np.array_equal(x, z)
    clean = Renderer(rig, CLEAN, seed=5)
    img = clean.render(parts, noise=False)[0]
    uv = np.rint(project(rig.cameras[0].dlt, np.zeros((1, 3)))[0]).astype(int)
    ratio = img[uv[1], uv[0]] / clean.backgrounds[0][uv[1], uv[0]]
    assert ratio == pytest.approx(CLEAN.body_transmission, abs=0.01)
    assert img.dtype == np.uint8 and img.shape == (512, 512)
