"""The optimisers' quantum objective: coherence length and purity states, without cancellation."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from testkit import MODELS

from saddlectl.errors import ConfigError
from saddlectl.linear.gaussian import LinearGaussianModel
from saddlectl.model import load_model
from saddlectl.protocols.coherence import protocol_coherence
from saddlectl.protocols.gaussian import ExpansionObjective, initial_covariance, predicted_metrics
from saddlectl.protocols.optimal import (
    MAX_PHASE_STEP,
    CovarianceIntegrator,
    ProblemSetup,
    optimal_switching,
)
from saddlectl.protocols.protocol import Protocol

SLEW = 1e12
COHERENCE = ExpansionObjective(quantity="coherence", perp_weight=0.0, axial_weight=0.0)


@pytest.fixture(scope="module")
def lgm():
    return LinearGaussianModel(load_model(MODELS / "quantum_uhv.yaml"))


@pytest.fixture(scope="module")
def omega_c(lgm):
    return lgm.model.omega_c_closed_form()


@pytest.fixture(scope="module")
def covariance0(lgm, omega_c):
    return initial_covariance(lgm, 1.5 * omega_c, theta_rad=0.0, kind="lqg", input_weight=0.1)


def _rk4_state(integ, protocol, omega_max, lgm, step):
    """The integrator's state at T, phase by phase through the protocol's knots."""
    state, theta = integ.initial_state(), protocol.theta0_rad
    for k in range(protocol.times_s.size - 1):
        h = protocol.times_s[k + 1] - protocol.times_s[k]
        a, b = protocol.omega_rad_s[k], protocol.omega_rad_s[k + 1]
        n = max(4, math.ceil(h * (2 * omega_max + lgm.series.rate_scale_rad_s) / step))
        state = integ.advance(state, theta, a, (b - a) / h, h, n)
        theta += 0.5 * h * (a + b)
    return np.asarray(state, float).ravel()


def test_integrator_quantum_states_match_the_adaptive_propagation(lgm, omega_c, covariance0):
    """The RK4 determinant and log-determinant states agree with propagate_coherence (DOP853,
    rtol 1e-10) to 1e-6 after an expansion of more than 1e3 in s_x (measured 1.2e-8)."""
    w0 = 1.5 * omega_c
    pr = Protocol.switching([w0, 0.0], [3e-6, 12e-6 - w0 / SLEW], SLEW, omega_max_rad_s=2 * w0)
    exact = protocol_coherence(lgm, pr, [0.0, pr.duration_s], covariance0)
    integ = CovarianceIntegrator(lgm, covariance0, quantum=True, axis=0)
    state = _rk4_state(integ, pr, 2 * w0, lgm, MAX_PHASE_STEP)
    det_exact = exact.marginal_determinants[-1, 0] / exact.marginal_determinants[0, 0]
    growth = math.sqrt(exact.covariances[-1][0, 0] / covariance0[0, 0])
    assert growth > 1e3
    assert state[36] == pytest.approx(det_exact, rel=1e-6)
    assert state[73] == pytest.approx(exact.log_determinant[-1] - exact.log_determinant[0], abs=1e-6)


def test_coherence_objective_is_minus_the_log_gain(lgm, omega_c, covariance0):
    w0 = 1.5 * omega_c
    pr = Protocol.switching([w0, 0.0], [2e-6, 8e-6 - w0 / SLEW], SLEW, omega_max_rad_s=2 * w0)
    m = predicted_metrics(lgm, COHERENCE, pr, covariance0)
    c = protocol_coherence(lgm, pr, [0.0, pr.duration_s], covariance0)
    xi = c.coherence_length_m()[:, 0]
    assert m["objective_J"] == pytest.approx(-math.log(xi[-1] / xi[0]), rel=1e-10)
    assert m["coherence_gain"] == pytest.approx(xi[-1] / xi[0], rel=1e-12)
    assert m["purity_final"] == pytest.approx(c.purity()[-1], rel=1e-12)
    assert "coherence_gain" not in predicted_metrics(lgm, ExpansionObjective(), pr, covariance0)


@pytest.mark.parametrize("kwargs, message", [
    ({"quantity": "phase"}, "objective.quantity"),
    ({"quantity": "coherence", "direction_rad": 0.3}, "objective.direction_rad"),
    ({"purity_floor": 1.0}, "objective.purity_floor"),
])
def test_objective_rejects_bad_values(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        ExpansionObjective(**kwargs)


def test_purity_floor_above_the_initial_purity_is_rejected(lgm, omega_c, covariance0):
    setup = ProblemSetup(1.5 * omega_c, 10e-6, 3 * omega_c, SLEW, covariance0,
                         ExpansionObjective(quantity="coherence", purity_floor=0.5))
    with pytest.raises(ConfigError, match=r"purity_floor.*initial purity"):
        optimal_switching(lgm, setup, [1.5 * omega_c, 0.0], grid_points=4, starts=1)


def test_switching_for_coherence_is_certified_by_ipopt(lgm, omega_c, covariance0):
    """IPOPT refines the grid optimum (dwell times scaled, as simple bounds: before, its first
    trial points integrated negative dwell times and it stopped on an invalid number)."""
    w0 = 1.5 * omega_c
    setup = ProblemSetup(w0, 10e-6, 2 * omega_c, SLEW, covariance0, COHERENCE)
    result = optimal_switching(lgm, setup, [w0, 1.05 * omega_c, 0.0], grid_points=6, starts=2)
    assert result.status == "Solve_Succeeded"
    assert result.metrics["objective_J"] <= result.initial_metrics["objective_J"] + 1e-9
    assert result.metrics["coherence_gain"] > 1.0


def test_free_flight_states_match_the_adaptive_propagation(lgm, omega_c, covariance0):
    """After a light-off the integrator's free-flight steps (free Jacobian, gas noise) continue the
    saddle phases as propagate_coherence does with the break (measured: covariance 1.7e-9 of
    sqrt(P_ii P_jj), determinant 2e-8, ln det P 2.5e-9)."""
    w0 = 1.5 * omega_c
    lit = Protocol.switching([w0, 0.0], [2e-6, 4e-6 - w0 / SLEW], SLEW, omega_max_rad_s=2 * w0)
    assert lit.duration_s == pytest.approx(6e-6, rel=1e-12)
    released = Protocol(np.r_[lit.times_s, 10e-6], np.r_[lit.omega_rad_s, 0.0],
                        omega_max_rad_s=2 * w0, slew_limit_rad_s2=SLEW, light_off_s=6e-6)
    integ = CovarianceIntegrator(lgm, covariance0, quantum=True, axis=0)
    state = integ.advance_free(_rk4_state(integ, lit, 2 * w0, lgm, MAX_PHASE_STEP), 4e-6, 40)
    state = np.asarray(state, float).ravel()
    exact = protocol_coherence(lgm, released, [0.0, 10e-6], covariance0)
    p, ref = np.asarray(integ.covariance(state)), exact.covariances[-1]
    scale = np.sqrt(np.outer(np.diag(ref), np.diag(ref)))
    assert np.max(np.abs(p - ref) / scale) < 1e-6
    det_exact = exact.marginal_determinants[-1, 0] / exact.marginal_determinants[0, 0]
    assert state[36] == pytest.approx(det_exact, rel=1e-6)
    assert state[73] == pytest.approx(exact.log_determinant[-1] - exact.log_determinant[0], abs=1e-6)


def test_release_beats_the_recoil_limit_under_the_purity_floor(lgm, omega_c, covariance0):
    """With the light-off time as a variable the optimum switches the light off after the stop
    and ends with a larger coherence length than any light-on protocol (recoil-capped), its purity
    above the floor."""
    w0 = 1.5 * omega_c
    objective = ExpansionObjective(quantity="coherence", perp_weight=0.0, axial_weight=0.0,
                                   purity_floor=1e-3)
    setup = ProblemSetup(w0, 10e-6, 2 * omega_c, SLEW, covariance0, objective)
    released = optimal_switching(lgm, setup, [w0, 0.0], release=True, grid_points=6, starts=1)
    lit = optimal_switching(lgm, dataclasses.replace(setup, objective=COHERENCE), [w0, 0.0],
                            grid_points=6, starts=1)
    pr = released.protocol
    assert released.status == "Solve_Succeeded"
    assert pr.light_off_s is not None and pr.times_s[-2] <= pr.light_off_s < pr.duration_s
    assert released.metrics["purity_final"] >= 1e-3 * (1 - 1e-6)
    assert released.metrics["coherence_gain"] > 2 * lit.metrics["coherence_gain"]


def test_optimization_result_record_round_trip():
    from saddlectl.protocols.gaussian import ExpansionMetrics
    from saddlectl.protocols.optimal import OptimizationResult

    pr = Protocol(np.array([0.0, 1e-6, 3e-6]), np.array([2e6, 2e6, 0.0]), omega_max_rad_s=3e6,
                  slew_limit_rad_s2=1e12, label="stop", light_off_s=2.5e-6)
    metrics = ExpansionMetrics(-1.5, 80.0, 0.9, 1.1, 1e-9, 1e-7, 0.0, 1e-15, 1e-8, 1e-11, coherence_gain=30.0)
    initial = dataclasses.replace(metrics, objective_J=-0.5, coherence_gain=None)
    result = OptimizationResult(pr, metrics, -1.25, "Solve_Succeeded", 12, initial, 3e-9)
    record = result.as_record()
    assert "coherence_gain" not in record["initial_metrics"]  # a mapping of the fields present
    back = OptimizationResult.from_record(record)
    np.testing.assert_array_equal(back.protocol.times_s, pr.times_s)
    assert (back.protocol.label, back.protocol.light_off_s) == ("stop", 2.5e-6)
    assert (back.metrics, back.solver_objective, back.status, back.iterations, back.initial_metrics,
            back.kkt_residual) == (metrics, -1.25, "Solve_Succeeded", 12, initial, 3e-9)
