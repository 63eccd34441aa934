"""The expansion kinds' sweeps as tasks (saddlectl.studies.expansion_tasks): the same on every executor."""

import numpy as np
import pytest
from testkit import MODELS

from saddlectl import load_model
from saddlectl.linear.gaussian import LinearGaussianModel
from saddlectl.protocols.optimal import optimal_switching
from saddlectl.studies.executors import LocalPoolExecutor
from saddlectl.studies.expansion_setup import ExpansionParams, setup_problem
from saddlectl.studies.expansion_tasks import optimal_switchings
from saddlectl.studies.registry import StudyContext

#: two level sequences of a small search (the smoke settings of expansion_switching)
SEQUENCES = {"one_stop": [1.5, 0.0], "pause": [1.5, 1.05, 0.0]}
OPTIONS = {"grid_points": 4, "starts": 1, "max_iter": 10}


@pytest.fixture(scope="module")
def problem():
    model = load_model(MODELS / "paper_feedback.yaml")
    params = ExpansionParams(duration_s=10e-6, n_particles=2)
    return model, params


def _same(a, b):
    np.testing.assert_array_equal(a.protocol.times_s, b.protocol.times_s)
    np.testing.assert_array_equal(a.protocol.omega_rad_s, b.protocol.omega_rad_s)
    for key in ("label", "light_off_s"):
        assert getattr(a.protocol, key) == getattr(b.protocol, key)
    assert (a.metrics, a.solver_objective, a.status, a.iterations) == (
        b.metrics, b.solver_objective, b.status, b.iterations)


def test_switching_tasks_serial_and_process_pool_identical(problem):
    """Each level sequence optimised in a worker process gives the protocol of the serial run, bit for
    bit, and both are the direct optimal_switching of the kind's own model."""
    model, params = problem
    serial = optimal_switchings(model, params, StudyContext(show_progress=False), SEQUENCES, **OPTIONS)
    with LocalPoolExecutor(2) as pool:
        ctx = StudyContext(show_progress=False, executor=pool)
        pooled = optimal_switchings(model, params, ctx, SEQUENCES, **OPTIONS)
    assert list(ctx.task_errors) == ["switching/one_stop", "switching/pause"]
    assert all(error is None for error in ctx.task_errors.values())
    _, setup, oc = setup_problem(model, params)
    for name, ratios in SEQUENCES.items():
        (a, time_a), (b, time_b) = serial[name], pooled[name]
        assert time_a > 0 and time_b > 0
        _same(a, b)
        levels = [r * oc for r in ratios]
        levels[0] = setup.omega0_rad_s
        _same(a, optimal_switching(LinearGaussianModel(model), setup, levels, **OPTIONS))
