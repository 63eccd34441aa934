"""Tests of the discrete Kalman filter (:mod:`saddlectl.control.kalman`).

Closed forms (a scalar filter by hand, scipy's discrete Riccati solver for the stationary filter)
and internal consistency (batched == looped, covariance form == gain form, filter form ==
predictor form). The random test systems are O(1) and well conditioned (multipliers of
A (I - M C) below 0.95), so the tolerances are ~1e3 roundings.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import linalg

from saddlectl.control.kalman import (
    KalmanFilter,
    kalman_recursion,
    measurement_update,
    stationary_kalman,
    time_update,
)
from saddlectl.errors import ConfigError


def rel(a, b):
    return float(np.linalg.norm(np.asarray(a) - b) / np.linalg.norm(b))


@pytest.fixture(scope="module")
def system():
    """A 4-state, 2-output time-invariant system (A with spectral radius 1.05: one unstable mode)."""
    rng = np.random.default_rng(7)
    q, _ = np.linalg.qr(rng.standard_normal((4, 4)))
    a = q @ np.diag([1.05, 0.9, -0.7, 0.5]) @ q.T
    c = rng.standard_normal((2, 4))
    g = rng.standard_normal((4, 4))
    w = 0.1 * g @ g.T + 0.05 * np.eye(4)
    v = np.array([[0.3, 0.05], [0.05, 0.2]])
    return a, c, w, v


def test_scalar_filter_by_hand():
    # x+ = 0.9 x + 0.5 u + w, Var w = 0.5; y = x + v, Var v = 2; P_0 = 1, xhat_0 = 0
    # update: S = 3, M = 1/3, P_post = 2/3 (both forms), xhat = 0 + (3 - 0)/3 = 1
    # predict: P_1 = 0.81 * 2/3 + 0.5 = 1.04, xhat_1 = 0.9 + 0.5 * 1 = 1.4
    a, b, w, v = np.array([[0.9]]), np.array([[0.5]]), np.array([[0.5]]), np.array([[2.0]])
    c = np.array([[1.0]])
    for joseph in (True, False):
        upd = measurement_update(np.array([[1.0]]), c, v, joseph=joseph)
        assert upd.gain[0, 0] == pytest.approx(1 / 3, rel=1e-15)
        assert upd.covariance[0, 0] == pytest.approx(2 / 3, rel=1e-15)
        assert time_update(upd.covariance, a, w)[0, 0] == pytest.approx(1.04, rel=1e-15)
    kf = KalmanFilter(c, 1, initial_covariance=[[1.0]], measurement_covariance=v)
    assert kf.update(np.array([[3.0]]))[0, 0] == pytest.approx(1.0, rel=1e-15)
    assert kf.predict(a, input_matrix=b, u=np.array([[1.0]]), noise_covariance=w)[0, 0] == \
        pytest.approx(1.4, rel=1e-15)
    assert kf.covariance[0, 0] == pytest.approx(1.04, rel=1e-15)
    # second step: M = 1.04 / 3.04; recursion of the same numbers
    rec = kalman_recursion(np.stack([a, a]), c, np.stack([w, w]), v, np.array([[1.0]]))
    assert rec.gains[:, 0, 0] == pytest.approx([1 / 3, 1.04 / 3.04], rel=1e-15)
    p2 = 0.81 * 1.04 * 2 / 3.04 + 0.5
    assert rec.final_covariance[0, 0] == pytest.approx(p2, rel=1e-15)
    # stationary: P^2 - (a^2 V - V + W) P - W V = 0 (positive root)
    lin = 0.81 * 2 - 2 + 0.5
    p_inf = 0.5 * (lin + math.sqrt(lin**2 + 4 * 0.5 * 2))
    st = stationary_kalman(a, c, w, v)
    assert st.covariance[0, 0] == pytest.approx(p_inf, rel=1e-13)
    assert st.gain[0, 0] == pytest.approx(p_inf / (p_inf + 2), rel=1e-13)
    assert st.predictor_gain[0, 0] == pytest.approx(0.9 * p_inf / (p_inf + 2), rel=1e-13)


def test_stationary_gain_is_the_dual_dare_solution(system):
    a, c, w, v = system
    p = linalg.solve_discrete_are(a.T, c.T, w, v)
    m = p @ c.T @ np.linalg.inv(c @ p @ c.T + v)
    d = np.array([1.0, 3.0, 0.2, 10.0])  # scaled units give the same solution
    for st in (stationary_kalman(a, c, w, v), stationary_kalman(a, c, w, v, state_scale=d,
                                                               output_scale=5.0)):
        assert rel(st.covariance, p) < 1e-12  # found 1e-15
        assert rel(st.gain, m) < 1e-12
        assert rel(st.predictor_gain, a @ m) < 1e-12
    assert np.max(np.abs(np.linalg.eigvals(a - a @ m @ c))) < 0.95  # found 0.79
    # the time-invariant recursion converges to it from any start (errors contract like
    # rho^2 = 0.62 per step: 400 steps are plenty)
    n = 400
    rec = kalman_recursion(np.broadcast_to(a, (n, 4, 4)), c, np.broadcast_to(w, (n, 4, 4)), v,
                           np.stack([np.zeros((4, 4)), 100 * np.eye(4)]))
    for j in range(2):
        assert rel(rec.prior_covariances[j, -1], p) < 1e-12
        assert rel(rec.gains[j, -1], m) < 1e-12


def test_joseph_and_standard_forms_agree(system):
    a, c, w, v = system
    p = linalg.solve_discrete_are(a.T, c.T, w, v)
    joseph = measurement_update(p, c, v, joseph=True)
    plain = measurement_update(p, c, v, joseph=False)
    assert rel(plain.covariance, joseph.covariance) < 1e-13
    assert np.array_equal(plain.gain, joseph.gain)


def test_batched_equals_looped(system):
    a, c, w, v = system
    rng = np.random.default_rng(3)
    n = 30
    a_k = a + 0.05 * rng.standard_normal((n, 4, 4))  # time varying
    w_k = np.array([w * (1 + 0.5 * np.sin(k)) for k in range(n)])
    p0 = np.stack([np.eye(4), 2 * w, 0.1 * np.eye(4)])
    batch = kalman_recursion(a_k, c, w_k, v, p0)
    for j in range(3):
        one = kalman_recursion(a_k, c, w_k, v, p0[j])
        assert rel(batch.gains[j], one.gains) < 1e-14
        assert rel(batch.prior_covariances[j], one.prior_covariances) < 1e-14
    # the ensemble filter: 5 particles at once == 5 one-particle filters (covariance form, one
    # particle without a measurement)
    y = rng.standard_normal((n, 5, 2))
    u = rng.standard_normal((n, 5, 1))
    b = rng.standard_normal((4, 1))
    valid = np.array([True, True, False, True, True])
    x0 = rng.standard_normal((5, 4))
    ens = KalmanFilter(c, 5, initial_estimate=x0, initial_covariance=p0[0], measurement_covariance=v)
    singles = [KalmanFilter(c, 1, initial_estimate=x0[i:i + 1], initial_covariance=p0[0],
                            measurement_covariance=v) for i in range(5)]
    for k in range(n):
        ens.update(y[k], valid=valid)
        ens.predict(a_k[k], input_matrix=b, u=u[k], noise_covariance=w_k[k])
        for i, f in enumerate(singles):
            if valid[i]:
                f.update(y[k, i:i + 1])
            else:
                f.update(f.x_hat @ c.T)  # zero innovation
            f.predict(a_k[k], input_matrix=b, u=u[k, i:i + 1], noise_covariance=w_k[k])
    assert rel(ens.x_hat, np.vstack([f.x_hat for f in singles])) < 1e-13
    assert rel(ens.covariance, singles[0].covariance) < 1e-14


def test_gain_form_and_predictor_form_equal_the_covariance_form(system):
    a, c, w, v = system
    rng = np.random.default_rng(4)
    n = 20
    b = rng.standard_normal((4, 2))
    y = rng.standard_normal((n, 3, 2))
    u = rng.standard_normal((n, 3, 2))
    p0 = np.eye(4)
    rec = kalman_recursion(np.broadcast_to(a, (n, 4, 4)), c, np.broadcast_to(w, (n, 4, 4)), v, p0)
    cov_form = KalmanFilter(c, 3, initial_covariance=p0, measurement_covariance=v)
    gain_form = KalmanFilter(c, 3)
    predictor = KalmanFilter(c, 3)
    for k in range(n):
        cov_form.update(y[k])
        cov_form.predict(a, input_matrix=b, u=u[k], noise_covariance=w)
        gain_form.update(y[k], gain=rec.gains[k])
        gain_form.predict(a, input_matrix=b, u=u[k])
        predictor.predict_with_innovation(a, y[k], gain=a @ rec.gains[k], input_matrix=b, u=u[k])
        assert rel(cov_form.covariance, rec.prior_covariances[k + 1] if k + 1 < n
                   else rec.final_covariance) < 1e-14
    assert rel(gain_form.x_hat, cov_form.x_hat) < 1e-13
    assert rel(predictor.x_hat, cov_form.x_hat) < 1e-13
    cov_form.reset()
    assert np.array_equal(cov_form.x_hat, np.zeros((3, 4))) and np.array_equal(cov_form.covariance, p0)


def test_bad_filter_inputs(system):
    a, c, _, v = system
    with pytest.raises(ConfigError, match="measurement_covariance"):
        KalmanFilter(c, 2, initial_covariance=np.eye(4))
    with pytest.raises(ConfigError, match="initial_estimate"):
        KalmanFilter(c, 2, initial_estimate=np.zeros((3, 4)))
    with pytest.raises(ConfigError, match="gain"):
        KalmanFilter(c, 2).update(np.zeros((2, 2)))
    with pytest.raises(ConfigError, match="noise_covariance"):
        KalmanFilter(c, 2, initial_covariance=np.eye(4), measurement_covariance=v).predict(a)
    with pytest.raises(ConfigError, match="kalman_recursion"):
        kalman_recursion(np.zeros((3, 4, 4)), c, np.zeros((2, 4, 4)), v, np.eye(4))
