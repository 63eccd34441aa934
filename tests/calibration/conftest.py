"""Fixtures of the calibration tests (records of a hidden truth: ``tests/calibration_records.py``)."""

import numpy as np
import pytest
from calibration_records import omega_rad_s, simulate_records, start_model

from saddlectl.calibration import fit_records


@pytest.fixture(scope="session")
def linear_records():
    """Twelve 12 ms records of the truth on the simulator's linearised plant (fixed seed)."""
    return simulate_records(n_records=12, duration_s=12e-3, seed=2901)


@pytest.fixture(scope="session")
def linear_fit(linear_records):
    """``linear_fit(i)``: the default fit (power and pressure free, from :func:`start_model`) of
    linear record ``i`` alone, computed once per session and shared by the tests that need it."""
    cache = {}

    def fit(i: int):
        if i not in cache:
            cache[i] = fit_records(start_model(), linear_records[i:i + 1], omega_rad_s=omega_rad_s())
        return cache[i]

    return fit


#: a hidden cross-talk matrix [V/m] (rows channels x, y, z; columns lab x, y, z)
CROSS_TALK_V_PER_M = np.array([[2.0e5, 0.3e5, -0.2e5],
                               [-0.25e5, 3.0e5, 0.15e5],
                               [0.1e5, -0.12e5, 1.0e5]])


@pytest.fixture(scope="session")
def cross_talk_record():
    """One 12 ms record read out through :data:`CROSS_TALK_V_PER_M` (fixed seed)."""
    return simulate_records(n_records=1, duration_s=12e-3, seed=2907, gains=CROSS_TALK_V_PER_M)
