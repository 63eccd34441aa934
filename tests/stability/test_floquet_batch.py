"""The one batched Floquet API for lab-frame systems: ``floquet_batch(systems)``.

Setup: ``models/paper_table1.yaml`` (ideal trap and an elliptic beam, lab and rotating frames).
"""

from pathlib import Path

import numpy as np
import pytest

from saddlectl import load_model
from saddlectl.errors import ConfigError
from saddlectl.stability import FloquetBatchResult, FloquetStatus, floquet_batch, lab_frame_system

MODELS = Path(__file__).resolve().parents[2] / "models"


@pytest.fixture(scope="module")
def systems():
    model = load_model(MODELS / "paper_table1.yaml")
    oc = model.omega_c_closed_form()
    return [lab_frame_system(model, r * oc, ellipticity=e) for e in (0.0, 0.1) for r in (0.8, 1.5)]


def test_systems_give_the_full_batch_result(systems):
    batch = floquet_batch(systems)
    assert isinstance(batch, FloquetBatchResult) and batch.multipliers.shape == (4, 6)
    assert all(s is FloquetStatus.OK for s in batch.status)
    for k, system in enumerate(systems):
        single = system.floquet()
        # the same discretization as the system's own analysis (0 steps: constant, from eig(A))
        expected_steps = 0 if system.lti else int(np.prod(system.discretization()))
        assert batch.n_steps[k] == expected_steps
        np.testing.assert_allclose(np.abs(batch.multipliers[k]), np.abs(single.multipliers),
                                   rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(batch.exponents[k].real, single.exponents.real,
                                   rtol=1e-9, atol=1e-9 * system.series_damping())
        # the monodromy is that of the SI state: its eigenvalues are the multipliers (to their
        # condition, ~1e-12 relative here for the largest)
        top = np.max(np.abs(np.linalg.eigvals(batch.monodromy[k])))
        assert top == pytest.approx(batch.max_abs_multiplier[k], rel=1e-9)
        np.testing.assert_array_equal(batch.balancing[k], system.scale)
    assert batch.n_intervals * batch.substeps == batch.n_steps.max()


def test_systems_take_no_options_and_must_be_registered(systems):
    with pytest.raises(ConfigError, match=r"takes no options .* n_intervals"):
        floquet_batch(systems, n_intervals=10)
    with pytest.raises(ConfigError, match=r"^systems: expected a non-empty sequence of one registered"):
        floquet_batch([object()])
    with pytest.raises(ConfigError, match=r"^period_s must be a non-empty 1-D array .*, got None$"):
        floquet_batch(lambda ts: np.zeros((*ts.shape, 2, 2)))
