"""Per-movie fits of the reconstructor: the hinge search."""

import numpy as np
import pytest

from hullrec.reconstruct import _refine_hinge


@pytest.mark.parametrize("peak", [(0.553, 0.251, 0.497), (0.5, -0.237, 0.41)])
def test_hinge_search_finds_a_peak_between_its_steps(rng, peak):
    peak = np.asarray(peak)
    a = rng.normal(size=(3, 3))
    curvature = a @ a.T + 3 * np.eye(3)  # positive definite: one peak, axes not aligned

    def score(h):
        d = h - peak
        return 1.0 - d @ curvature @ d

    start = peak + np.array([0.1, -0.07, 0.05])
    found = _refine_hinge(start, score)
    # the coordinate search alone ends on its 20 µm grid; the quadratic finish gets closer
    assert np.linalg.norm(found - peak) < 0.002


def test_hinge_search_keeps_its_point_when_the_quadratic_is_no_peak():
    # a ridge (no maximum of the quadratic): the coordinate search's end is kept
    def score(h):
        return -abs(h[0] - 0.3)

    found = _refine_hinge(np.array([0.5, 0.2, 0.1]), score)
    assert found[0] == pytest.approx(0.3, abs=0.02)
    np.testing.assert_allclose(found[1:], [0.2, 0.1])
