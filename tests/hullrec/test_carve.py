"""Coarse-to-fine carving equals the exhaustive carve, and measures known solids."""

import numpy as np
import pytest

from calibration import project
from hullrec.carve import carve, carve_naive, pixels_per_mm, projection_matrices
from hullrec.parts import silhouette_axis, supported_mask
from hullrec.segment import Silhouettes


def _image(rig, pts):
    """Exact silhouettes of a solid sampled by ``pts`` (N, 3): the pixels its samples fall in."""
    out = []
    for cam in rig.cameras:
        h, w = cam.height, cam.width
        mask = np.zeros((h, w), np.uint8)
        uv = project(cam.dlt, pts)
        col, row = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
        ok = (col >= 0) & (col < w) & (row >= 0) & (row < h)
        mask[row[ok], col[ok]] = 1
        out.append(mask)
    return out


def _ball(centre, radius, step=0.01):
    ax = np.arange(-radius, radius + step, step)
    g = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1).reshape(-1, 3)
    return centre + g[np.sum(g**2, 1) <= radius**2]


def test_coarse_to_fine_matches_naive(rig):
    centre = np.array([0.3, -0.2, 0.1])
    masks = _image(rig, _ball(centre, 0.6))
    p = projection_matrices(rig.dlt)
    hull = carve(p, masks, centre=centre, half_size_mm=1.2, voxel_mm=0.05, levels=4)
    naive = carve_naive(p, masks, centre=hull.origin + (hull.shape[0] - 1) / 2 * 0.05,
                        half_size_mm=hull.shape[0] * 0.05 / 2, voxel_mm=0.05)
    a = {tuple(x) for x in np.round(hull.points / 0.05, 3)}
    b = {tuple(x) for x in np.round(naive / 0.05, 3)}
    assert a == b
    assert np.linalg.norm(hull.points.mean(0) - centre) < 0.01
    vol = len(hull) * 0.05**3
    assert 4 / 3 * np.pi * 0.6**3 <= vol * 1.05  # a visual hull contains the solid


def _ellipsoid(rng, n=40000):
    """A random long axis and its prolate ellipsoid's samples (1.2 × 0.4 × 0.4 mm semi-axes,
    about the origin)."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    r = rng.uniform(0, 1, n) ** (1 / 3)
    b = np.cross(axis, [0.3, 0.5, 0.8])
    b /= np.linalg.norm(b)
    c = np.cross(axis, b)
    return axis, (u * r[:, None]) @ np.array([1.2 * axis, 0.4 * b, 0.4 * c])


def _angle(a, b):
    return np.degrees(np.arccos(min(1.0, abs(a @ b))))


def test_silhouette_axis_of_an_ellipsoid(rig, rng):
    p = projection_matrices(rig.dlt)
    for _ in range(5):
        axis, pts = _ellipsoid(rng)
        sil = [Silhouettes(m, m, m) for m in _image(rig, pts)]
        assert _angle(silhouette_axis(p, sil), axis) < 1.0


def test_silhouette_axis_keeps_to_what_the_hull_supports(rig, rng):
    """A dark blob beside the body in one view only (two wings overlapping along its line of
    sight, as dark as the body there and light in the other views) turns that view's axis;
    kept to the hull's voxels, the axis is the body's."""
    p = projection_matrices(rig.dlt)
    look = p[:, 2, :3] / np.linalg.norm(p[:, 2, :3], axis=1, keepdims=True)
    turned, kept = [], []
    for _ in range(6):
        axis, pts = _ellipsoid(rng)
        masks = _image(rig, pts)
        # the view most nearly along the body, where a blob weighs most; the blob a ball
        # (0.25 mm) beside the body's front half, beside it in the other views too
        k = int(np.argmax(np.abs(look @ axis)))
        across = np.cross(axis, look[k])
        across /= np.linalg.norm(across)
        ball = _ball(0.5 * axis + 0.75 * across, 0.25)
        masks[k] = masks[k] | _image(rig, ball)[k]
        sil = [Silhouettes(m, m, m) for m in masks]
        hull = carve(p, masks, centre=np.zeros(3), half_size_mm=1.6, voxel_mm=0.05, levels=4,
                     body=masks)
        turned.append(_angle(silhouette_axis(p, sil), axis))
        kept.append(_angle(silhouette_axis(p, sil, hull.points[hull.body], hull.voxel_mm),
                           axis))
    # where the blob's cone crosses the others' body cones the hull keeps a little of it
    assert np.all(np.array(kept) < np.array(turned) / 3)
    assert np.median(kept) < 0.5
    assert min(turned) > 2.0
    with pytest.raises(ValueError, match="voxel size"):
        silhouette_axis(p, sil, hull.points[hull.body])


def test_supported_mask_in_a_window_crops_the_whole_image(rig, rng):
    """In a window (any offset, points projecting beyond its edges too) the support is the
    whole image's cropped; every point's pixel is marked, and nothing farther than the reach."""
    p = projection_matrices(rig.dlt)[1]
    points = rng.normal(scale=0.3, size=(500, 3))
    cam = rig.cameras[1]
    whole = supported_mask(p, (cam.height, cam.width), (0, 0), points, 0.05)
    uv = np.rint(project(cam.dlt, points)).astype(int)
    assert whole[uv[:, 1], uv[:, 0]].all()
    r0, c0 = uv[:, 1].min() + 7, uv[:, 0].min() + 11   # a window that cuts the points
    win = supported_mask(p, (60, 50), (r0, c0), points, 0.05)
    np.testing.assert_array_equal(win, whole[r0:r0 + 60, c0:c0 + 50])
    reach = 0.05 * np.sqrt(3) / 2 * pixels_per_mm(p, points.mean(0)) + 1.5
    rows, cols = np.nonzero(whole)
    gap = np.min(np.hypot(rows[:, None] - uv[None, :, 1], cols[:, None] - uv[None, :, 0]), 1)
    assert gap.max() <= reach


def test_empty_cube_gives_empty_hull(rig):
    p = projection_matrices(rig.dlt)
    masks = [np.zeros((c.height, c.width), np.uint8) for c in rig.cameras]
    hull = carve(p, masks, centre=np.zeros(3), half_size_mm=1.0)
    assert len(hull) == 0


@pytest.mark.parametrize("levels", [1, 3, 5])
def test_levels_do_not_change_the_result(rig, levels):
    centre = np.zeros(3)
    masks = _image(rig, _ball(centre, 0.4))
    p = projection_matrices(rig.dlt)
    ref = carve(p, masks, centre=centre, half_size_mm=0.8, voxel_mm=0.05, levels=1)
    hull = carve(p, masks, centre=centre, half_size_mm=0.8, voxel_mm=0.05, levels=levels)
    # the cube is rounded up to whole top voxels: compare the occupied points
    a = {tuple(x) for x in np.round(ref.points, 6)}
    b = {tuple(x) for x in np.round(hull.points, 6)}
    assert len(a ^ b) <= 0.02 * len(a)


def _points(hull):
    return {tuple(x) for x in np.round(hull.points / 0.05, 3)}


def test_a_voxel_beyond_an_image_border_is_not_carved_by_that_camera(rig):
    """The image of camera xy ends at the ball's centre: the half of the ball beyond its
    border is kept (the other two cameras alone carve it), exactly as the exhaustive carve
    with the same rule; nothing of the uncut hull is lost, and every voxel added projects
    beyond the border."""
    centre = np.array([0.3, -0.2, 0.1])
    masks = _image(rig, _ball(centre, 0.6))
    p = projection_matrices(rig.dlt)
    kw = {"centre": centre, "half_size_mm": 1.2, "voxel_mm": 0.05, "levels": 4}
    uncut = carve(p, masks, **kw)
    border = int(np.rint(project(rig.cameras[0].dlt, centre[None])[0, 0]))
    cut_masks = [masks[0][:, :border], masks[1], masks[2]]  # xy's image ends at column border
    cut = carve(p, cut_masks, **kw)
    naive = carve_naive(p, cut_masks, centre=cut.origin + (cut.shape[0] - 1) / 2 * 0.05,
                        half_size_mm=cut.shape[0] * 0.05 / 2, voxel_mm=0.05)
    assert _points(cut) == {tuple(x) for x in np.round(naive / 0.05, 3)}
    assert _points(uncut) <= _points(cut)
    added = np.array(sorted(_points(cut) - _points(uncut))) * 0.05
    assert len(added) > 0
    u = np.rint(project(rig.cameras[0].dlt, added)[:, 0])
    assert (u >= border).all()
    # where xy's image still holds the ball it carves as before
    inside = np.rint(project(rig.cameras[0].dlt, cut.points)[:, 0]) < border
    assert {tuple(x) for x in np.round(cut.points[inside] / 0.05, 3)} == \
        {tuple(x) for x in np.round(uncut.points[np.rint(project(
            rig.cameras[0].dlt, uncut.points)[:, 0]) < border] / 0.05, 3)}


def test_a_camera_whose_image_misses_the_cube_constrains_nothing(rig):
    """xy's image (20 x 20 px) far from the ball's: the hull is the other two cameras'; and a
    voxel that only one camera's image holds is not kept."""
    centre = np.array([0.3, -0.2, 0.1])
    masks = _image(rig, _ball(centre, 0.6))
    p = projection_matrices(rig.dlt)
    kw = {"centre": centre, "half_size_mm": 1.2, "voxel_mm": 0.05, "levels": 4}
    far = np.zeros((20, 20), np.uint8)  # xy's image: 20 x 20 px, far from the ball's image
    two = carve(p[1:], masks[1:], **kw)
    three = carve(p, [far, *masks[1:]], **kw)
    assert len(two) > 0 and _points(two) == _points(three)
    # one image alone places nothing along its rays: no voxel is held by a single view
    assert len(carve(p, [masks[0], far, far], **kw)) == 0
    ray = carve(p, [masks[0], far, far], **kw, min_views=1)
    naive = carve_naive(p, [masks[0], far, far], centre=ray.origin + (ray.shape[0] - 1) / 2
                        * 0.05, half_size_mm=ray.shape[0] * 0.05 / 2, voxel_mm=0.05,
                        min_views=1)
    assert len(ray) > len(two) and _points(ray) == {tuple(x) for x in np.round(naive / 0.05, 3)}
