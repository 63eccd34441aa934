"""Loop latency in the sampled LQG (saddlectl.control.delay)."""

from pathlib import Path

import numpy as np
import pytest

from saddlectl import load_model
from saddlectl.control.delay import DelayedLqgDesign, delay_design
from saddlectl.control.sampled import design_periodic_lqg, design_sampled_lti_lqg
from saddlectl.errors import ConfigError
from saddlectl.linear.sampled import commensurate_sample_rates
from saddlectl.verification.designs import simulate_designs

MODELS = Path(__file__).resolve().parents[2] / "models"


@pytest.fixture(scope="module")
def problem():
    model = load_model(MODELS / "paper_feedback.yaml")
    omega = 1.5 * model.omega_c_closed_form()
    fs = commensurate_sample_rates(omega, 20e6)[0]
    r = 100 * np.eye(3) / (model.mass_kg * omega**2)
    return model, omega, fs, r, design_periodic_lqg(model, omega, fs, R=r)


def _corr_error(a, b):
    """Largest |a - b| relative to the geometric mean of the diagonal entries (per sample)."""
    scale = np.sqrt(np.einsum("kii,kjj->kij", b, b))
    return float(np.max(np.abs(a - b) / scale))


@pytest.mark.parametrize("d", [0, 1])
def test_delay_0_and_1_are_the_filter_and_predictor_forms(problem, d):
    model, omega, fs, r, base = problem
    reference = design_periodic_lqg(model, omega, fs, R=r, delay_samples=d)
    delayed = delay_design(base, delay_samples=d)
    # two independent closed-loop formulations of the same controller: agree to rounding
    assert _corr_error(delayed.state_covariance, reference.state_covariance) < 1e-9


def test_delayed_gain_is_the_lqr_of_the_augmented_plant(problem):
    """The certainty-equivalent law (LQR gain K_{k+d} on the d-step prediction) equals the
    converged periodic Riccati recursion of the plant augmented with the force shift register."""
    _, _, _, _, base = problem
    d = 2
    delayed = delay_design(base, delay_samples=d)
    plant = base.plant
    units = plant.scales()
    dx, u0 = units.state, units.force_N
    n = base.n_gains
    a = plant.A_d / dx[None, :, None] * dx[None, None, :]
    b = plant.B_d / dx[None, :, None] * u0
    q = base.Q * dx[None, :, None] * dx[None, None, :]
    rr = base.R * u0**2
    na = 6 + 3 * d
    x = np.zeros((na, na))
    gains = np.empty((n, 3, na))
    for step in range(200 * n, 0, -1):  # backward over 200 periods from X = 0
        k = (step - 1) % n
        aa = np.zeros((na, na))
        aa[:6, :6], aa[:6, 6:9] = a[k], b[k]
        aa[6:9, 9:12] = np.eye(3)
        ba = np.zeros((na, 3))
        ba[9:12] = np.eye(3)
        qa = np.zeros((na, na))
        qa[:6, :6] = q[k]
        bx = ba.T @ x
        gain = np.linalg.solve(rr + bx @ ba, bx @ aa)
        x = qa + aa.T @ x @ aa - aa.T @ x @ ba @ gain
        x = 0.5 * (x + x.T)
        gains[k] = gain
    # the delayed controller's law with the true state: v = -K_{k+d} (Phi x + sum Phi B buf)
    expected = np.empty_like(gains)
    for k in range(n):
        p = np.zeros((6, na))
        p[:, :6] = np.eye(6)
        for j in range(d):
            ph = (k + j) % n
            p = a[ph] @ p
            p[:, 6 + 3 * j:9 + 3 * j] += b[ph]
        kd = base.K[(k + d) % n] * dx[None, :] / u0
        expected[k] = kd @ p
    assert np.max(np.abs(gains - expected)) < 1e-7 * np.max(np.abs(expected))
    # and the controller's C_c on [xhat; buffer] is that law after the measurement update
    assert delayed.n_controller_state == na


def _cost(des):
    """Mean LQG cost per sample, tr(Q_k h Sigma_x) + tr(R h Sigma_a), a = the applied force (d >= 1:
    the first buffered command, controller state entries 6:9)."""
    cov = des.covariance
    q, r = des.base.Q, des.base.R
    return float(np.mean(np.einsum("kij,kji->k", q, cov[:, :6, :6])
                         + np.einsum("ij,kji->k", r, cov[:, 12:15, 12:15])))


def test_latency_costs_and_lti_design_takes_it(problem):
    model, omega, fs, r, base = problem
    # a controller with less delay can emulate one with more: the optimal cost cannot decrease
    costs = [_cost(delay_design(base, delay_samples=d)) for d in (1, 4, 8)]
    assert costs[0] < costs[1] < costs[2]
    lti = design_sampled_lti_lqg(model, omega, fs, R=r, delay_samples=3)
    assert isinstance(lti, DelayedLqgDesign) and lti.kind == "lti" and lti.delay_samples == 3
    assert np.all(np.isfinite(lti.mode_occupations(model)))


def test_bad_latency_refused(problem):
    _, _, _, _, base = problem
    with pytest.raises(ConfigError, match="delay_samples: got -1"):
        delay_design(base, delay_samples=-1)
    with pytest.raises(ConfigError, match=rf"delay_samples: got {base.n_gains + 1}, expected at most"):
        delay_design(base, delay_samples=base.n_gains + 1)
    model, omega, fs, r, _ = problem
    predictor = design_periodic_lqg(model, omega, fs, R=r, delay_samples=1)
    with pytest.raises(ConfigError, match="delay_samples = 0"):
        delay_design(predictor, delay_samples=2)


def test_simulated_energy_matches_prediction_with_latency(problem):
    """Linear plant, d = 3 in the simulator's loop: the per-particle time-averaged energies are
    independent across particles; the mean must lie within 4 sigma (plus 3 % for the start from
    an empty force buffer and the finite window) of the prediction."""
    model, _omega, fs, _r, base = problem
    des = delay_design(base, delay_samples=3)
    run = simulate_designs(model, {"d3": des}, n_particles=24, duration_s=60e-6, dt_s=1 / (2 * fs),
                           seed=11, plant="linear", warmup_s=10e-6)["d3"]
    assert run.survived == 1.0
    dev = np.abs(run.simulated_energy_J - run.predicted_energy_J)
    assert np.all(dev < 4 * run.simulated_energy_sigma_J + 0.03 * run.predicted_energy_J)
