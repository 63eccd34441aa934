"""Monte Carlo checks of protocols as executor tasks (saddlectl.verification.protocols)."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest

from saddlectl.io.jsonable import dumps_lossless, loads_lossless
from saddlectl.linear.gaussian import LinearGaussianModel
from saddlectl.model import load_model
from saddlectl.protocols.gaussian import initial_covariance
from saddlectl.protocols.protocol import Protocol
from saddlectl.verification.protocols import (
    ProtocolCheck,
    compare_with_prediction,
    figures_at_T,
    simulate_protocol,
)

MODELS = Path(__file__).resolve().parents[2] / "models"
SLEW = 1e12


@pytest.fixture(scope="module")
def lgm():
    return LinearGaussianModel(load_model(MODELS / "paper_feedback.yaml"))


def _stop(w0: float) -> Protocol:
    return Protocol.switching([w0, 0.0], [1.0e-6, 2.0e-6], SLEW, omega_max_rad_s=2 * w0)


def test_pickled_task_gives_the_same_numbers_and_survives_the_checkpoint(lgm):
    """What a worker process gets (the pickled payload) computes bit for bit what this process
    does, and the result goes through the checkpoint's JSON codec unchanged."""
    w0 = 1.5 * lgm.model.omega_c_closed_form()
    task = ProtocolCheck(lgm, _stop(w0), initial_covariance(lgm, w0), 8, 5, 1e-9, "linear", n_snapshots=5)
    here = simulate_protocol(task)
    there = simulate_protocol(pickle.loads(pickle.dumps(task)))
    stored = loads_lossless(dumps_lossless(here))
    for key in ("time", "simulated_std", "alive", "outside"):
        np.testing.assert_array_equal(there[key], here[key])
        np.testing.assert_array_equal(stored[key], here[key])
    assert here["alive"][-1] == 8 and here["simulated_std"].shape == (here["time"].size, 3)


def test_linear_plant_agrees_with_the_propagation(lgm):
    """The linear plant of 300 particles against the differential Lyapunov equation through a stop
    (sigma of a sample std: 1/sqrt(2 (n - 1)) = 4.1 %; 4 sigma allowed)."""
    w0 = 1.5 * lgm.model.omega_c_closed_form()
    pr, p0 = _stop(w0), initial_covariance(lgm, w0)
    task = ProtocolCheck(lgm, pr, p0, 300, 11, 1e-9, "linear", n_snapshots=8)
    check = compare_with_prediction(simulate_protocol(task), lambda ts: lgm.propagate(pr, ts, p0)[1],
                                    protocol=pr, n_particles=300, plant="linear")
    ratio, sigma = check.std_ratio.values[1:], check.std_ratio_sigma.values[1:]
    assert np.all(np.abs(ratio - 1) < 4 * sigma)
    assert check.attrs["survival_fraction"] == 1.0
    spacing = check.time.values[1] - check.time.values[0]  # T: the nearest snapshot
    assert abs(check.time.values[check.attrs["index_at_T"]] - pr.duration_s) <= 0.5 * spacing


def test_a_wrong_prediction_is_flagged(lgm):
    """A prediction twice too wide fails at the first snapshot after t = 0 (the test can fail)."""
    w0 = 1.5 * lgm.model.omega_c_closed_form()
    pr, p0 = _stop(w0), initial_covariance(lgm, w0)
    ensemble = simulate_protocol(ProtocolCheck(lgm, pr, p0, 100, 3, 1e-9, "linear", n_snapshots=6))
    check = compare_with_prediction(ensemble, lambda ts: 4 * lgm.propagate(pr, ts, p0)[1], protocol=pr,
                                    n_particles=100, plant="linear")
    assert check.attrs["linear_failure_time_s"] == check.time.values[0]


def test_figures_at_T_of_a_comparison():
    """A synthetic ensemble of 50 particles (8 alive at the last snapshot), prediction 2 nm on each
    axis: the figures at the snapshot nearest T = 1 us."""
    times = np.array([0.0, 0.5e-6, 1.0e-6, 1.5e-6])
    sim = np.array([[2e-9, 2e-9, 2e-9], [2.1e-9, 2e-9, 1.9e-9], [3e-9, 2e-9, 1e-9], [9e-9, 9e-9, 9e-9]])
    ensemble = {"time": times, "alive": np.array([50, 50, 40, 8]), "simulated_std": sim,
                "outside": np.zeros(4), "linear_radius_m": 1e-7}
    pr = Protocol(np.array([0.0, 1e-6]), np.array([1e6, 0.0]), omega_max_rad_s=2e6, slew_limit_rad_s2=1e12)
    check = compare_with_prediction(ensemble, lambda ts: np.tile(np.eye(6) * 4e-18, (len(ts), 1, 1)),
                                    protocol=pr, n_particles=50, plant="full")
    figures = figures_at_T(check)
    assert figures["simulated_position_std_m"] == [3e-9, 2e-9, 1e-9]
    assert figures["mc_predicted_position_std_m"] == pytest.approx([2e-9] * 3, rel=1e-12)
    assert figures["std_ratio_sigma"] == pytest.approx(1 / np.sqrt(2 * 39), rel=1e-12)
    assert figures["survival_fraction"] == 0.8 and figures["n_particles"] == 50
    assert figures["linear_failure_time_s"] == 1e-6  # x 1.5 and z 0.5 times the prediction
