"""Per-movie fits of the reconstructor: the hinge search, the planform search."""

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


def test_planform_search_finds_the_best_fit(monkeypatch):
    """fit_planform: the coarse grid, then the local search, reach the best-fitting planform
    of a known score surface (peak at chord ratio 0.23, leading-edge share 0.13), both wings
    counted, within the search's last steps; the share stays ≤ 0.5."""
    import hullrec.reconstruct as rec

    calls = []

    def score(recon, items, h, planform):
        calls.append((len(items), planform))
        cr, f = planform
        return 1.0 - 10 * (cr - 0.23) ** 2 - 2 * (f - 0.13) ** 2

    monkeypatch.setattr(rec, "_wing_items", lambda samples: {"left": list(range(8)),
                                                             "right": list(range(8))})
    monkeypatch.setattr(rec, "_wing_score", score)
    (cr, f), best = rec.fit_planform(None, [], {"left": None, "right": None})
    assert {n for n, _ in calls} == {4, 8}  # the grid on every other frame, then all
    assert abs(cr - 0.23) <= 0.02 and abs(f - 0.13) <= 0.05
    assert best == pytest.approx(score(None, [], None, (cr, f)))
    (cr2, f2), _ = rec.fit_planform(None, [], {"left": None, "right": None},
                                    start=(0.4, 0.45), steps=((0.02, 0.05),))
    assert abs(cr2 - 0.23) <= 0.02 and abs(f2 - 0.13) <= 0.05
    assert all(0.0 <= pf[1] <= 0.5 for _, pf in calls)
