"""Fixtures of the calibration tests (records of a hidden truth: ``tests/calibration_records.py``)."""

import pytest
from calibration_records import simulate_records


@pytest.fixture(scope="session")
def linear_records():
    """Twelve 12 ms records of the truth on the simulator's linearised plant (fixed seed)."""
    return simulate_records(n_records=12, duration_s=12e-3, seed=2901)
