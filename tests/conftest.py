"""Shared fixtures: one seeded generator, the lab-like rig, the shared real-data folder."""

from pathlib import Path

import numpy as np
import pytest

from calibration.synthetic import lab_rig

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture
def rng():
    """The one seeded random generator of a test."""
    return np.random.default_rng(20151215)


@pytest.fixture(scope="session")
def rig():
    """Three near-orthogonal 512x512 cameras, f ≈ 6000 px, ≈ 40 µm/px (like the lab's)."""
    return lab_rig(seed=7)


@pytest.fixture
def shared_data():
    """``../shared/data`` next to the checkout; the test is skipped when it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared test data not found at {SHARED_DATA}")
    return SHARED_DATA
