"""The recovery protocol after a state expansion (study kind ``recovery``)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate
from testkit import MODELS

from saddlectl.control.lqg import (
    RotatingLqgController,
    ScheduledLqgController,
    closed_loop_transient,
    design_lti_lqg,
)
from saddlectl.control.sampled_schedule import sampled_closed_loop_transient
from saddlectl.errors import ConfigError
from saddlectl.frames import frame_transform
from saddlectl.linear.gaussian import LinearGaussianModel
from saddlectl.model import load_model
from saddlectl.protocols.gaussian import (
    ExpansionObjective,
    initial_covariance,
    peak_separation_m,
    transverse_escape_probability,
)
from saddlectl.protocols.optimal import ProblemSetup, optimal_switching
from saddlectl.protocols.recovery import exceedance, predicted_recapture, recovery_protocol
from saddlectl.simulator import simulate
from saddlectl.simulator.core import to_rotating_frame

SLEW = 1e12


@pytest.fixture(scope="module")
def problem():
    model = load_model(MODELS / "paper_feedback.yaml")
    lgm = LinearGaussianModel(model)
    w0 = 1.5 * model.omega_c_closed_form()
    setup = ProblemSetup(w0, 12e-6, 2 * model.omega_c_closed_form(), SLEW, initial_covariance(lgm, w0),
                         ExpansionObjective())
    return lgm, setup, optimal_switching(lgm, setup, [w0, 0.0], grid_points=8).protocol


def test_spin_up_at_the_slew_limit_from_the_end_of_the_expansion(problem):
    _, setup, expansion = problem
    w0, peak = setup.omega0_rad_s, 1.2 * setup.omega0_rad_s
    pr, settle = recovery_protocol(expansion, peak_rad_s=peak, omega0_rad_s=w0, cooling_s=5e-6,
                                   label="test")
    t_end = expansion.duration_s
    assert settle == pytest.approx(t_end + peak / SLEW + (peak - w0) / SLEW, rel=1e-12)
    np.testing.assert_allclose(pr.omega(np.array([t_end, t_end + peak / SLEW, settle, settle + 5e-6])),
                               [0.0, peak, w0, w0], rtol=1e-12, atol=1e-6)
    np.testing.assert_array_equal(pr.omega(expansion.times_s), expansion.omega_rad_s)
    assert pr.max_abs_domega_dt == pytest.approx(SLEW, rel=1e-9)
    assert pr.duration_s == pytest.approx(settle + 5e-6, rel=1e-12)


def test_predicted_recapture_counts_the_whole_spin_up(problem):
    """The largest escape probability over [T, settle] includes the one at T (the expansion's
    bound, <= 1 %) and grows while Omega is below Omega_c."""
    lgm, setup, expansion = problem
    w0 = setup.omega0_rad_s
    pr, settle = recovery_protocol(expansion, peak_rad_s=w0, omega0_rad_s=w0, cooling_s=5e-6,
                                   label="naive")
    radius = 0.1 * peak_separation_m(lgm.model)
    t_end = expansion.duration_s
    c = lgm.propagate(pr, [0.0, t_end], setup.covariance0)[1][-1]
    at_t = float(transverse_escape_probability(c[0, 0], c[0, 1], c[1, 1], radius))
    p = predicted_recapture(lgm, pr, setup.covariance0, start_s=t_end, settle_s=settle, radius_m=radius,
                            n=30)
    assert 0.0 <= p <= 1.0 - at_t + 1e-12
    assert at_t <= 0.0101


# ---------------------------------------------------------------------- staged LQG and its prediction
@pytest.fixture(scope="module")
def quantum():
    model = load_model(MODELS / "quantum_uhv.yaml")
    w0 = 1.5 * model.omega_c_closed_form()
    return model, w0, design_lti_lqg(model, w0, input_weight=0.1)


def test_filter_noise_factor_only_changes_the_filter(quantum):
    model, w0, nominal = quantum
    same = design_lti_lqg(model, w0, input_weight=0.1, filter_noise_factor=1.0)
    np.testing.assert_array_equal(same.L, nominal.L)
    fast = design_lti_lqg(model, w0, input_weight=0.1, filter_noise_factor=1e3)
    np.testing.assert_array_equal(fast.K, nominal.K)
    np.testing.assert_array_equal(fast.W, nominal.W)  # the plant's noise, not the filter's
    slowest = [-np.linalg.eigvals(d.A - d.L @ d.C).real.max() for d in (nominal, fast)]
    assert slowest[1] > 10 * slowest[0]  # 1.1e6 /s against 5.3e4 /s
    # the Riccati solution is the one of the inflated noise: A P + P A' + f W - P C' V^-1 C P = 0
    p = fast.P
    res = fast.A @ p + p @ fast.A.T + 1e3 * fast.W - p @ fast.C.T @ np.linalg.inv(fast.V) @ fast.C @ p
    assert np.abs(res).max() < 1e-8 * np.abs(1e3 * fast.W).max()
    with pytest.raises(ConfigError, match=r"filter_noise_factor: got -1.*> 0"):
        design_lti_lqg(model, w0, filter_noise_factor=-1.0)


def test_closed_loop_transient_against_the_lyapunov_ode(quantum):
    """Two stages (fast filter, then the nominal design) against direct integration of
    dSigma/dt = M Sigma + Sigma M' + N; at long times the stationary closed-loop covariance."""
    model, w0, nominal = quantum
    fast = design_lti_lqg(model, w0, input_weight=0.3, filter_noise_factor=100.0)
    p0 = 1e6 * nominal.closed_loop_covariance()[:6, :6]
    switch, times = 3e-6, np.array([0.0, 1e-6, 2.9e-6, 3.1e-6, 8e-6])
    got = closed_loop_transient([(0.0, fast), (switch, nominal)], p0, times)

    def ode(design, sigma, t0, t1):
        m = design.closed_loop_matrix()
        noise = np.zeros((12, 12))
        noise[:6, :6], noise[6:, 6:] = design.W, design.L @ design.V @ design.L.T
        scale = np.sqrt(np.diag(sigma) + np.diag(design.closed_loop_covariance()))
        ms = m * scale[None, :] / scale[:, None]
        ns = noise / np.outer(scale, scale)
        sol = integrate.solve_ivp(lambda t, y: (ms @ y.reshape(12, 12) + y.reshape(12, 12) @ ms.T
                                                + ns).ravel(),
                                  (t0, t1), (sigma / np.outer(scale, scale)).ravel(), method="DOP853",
                                  rtol=1e-10, atol=1e-14)
        return sol.y[:, -1].reshape(12, 12) * np.outer(scale, scale)

    sigma = np.pad(p0, ((0, 6), (0, 6)))
    ref, t_prev = [], 0.0
    for t in times:
        if t_prev < switch <= t:
            sigma = ode(fast, sigma, t_prev, switch)
            t_prev = switch
        design = fast if t < switch else nominal
        sigma = ode(design, sigma, t_prev, t) if t > t_prev else sigma
        t_prev = t
        ref.append(sigma)
    floor = np.diag(nominal.closed_loop_covariance())  # the estimate starts at zero
    for g, r in zip(got, ref, strict=True):
        d = np.sqrt(np.diag(r) + floor)
        assert np.abs((g - r) / np.outer(d, d)).max() < 1e-6
    late = closed_loop_transient([(0.0, fast), (switch, nominal)], p0, [2e-3])[0]
    s_inf = nominal.closed_loop_covariance()
    d = np.sqrt(np.diag(s_inf))
    assert np.abs((late - s_inf) / np.outer(d, d)).max() < 1e-6
    with pytest.raises(ConfigError, match="stages"):
        closed_loop_transient([(1e-6, nominal)], p0, times)


def test_scheduled_controller_waits_then_carries_the_estimate(quantum):
    model, w0, nominal = quantum
    fast = design_lti_lqg(model, w0, input_weight=0.1, filter_noise_factor=100.0)
    eq, fs, n = model.equilibrium_state[:3], 10e6, 2
    first, second = (RotatingLqgController(d, fs, eq, n) for d in (fast, nominal))
    ctrl = ScheduledLqgController([(0.0, first), (1e-6, second)], on_s=2e-6)
    rng = np.random.default_rng(1)
    for k in range(40):
        t = k / fs
        y = eq + 1e-8 * rng.standard_normal((n, 3))
        before = ctrl.x_hat.copy()
        force = ctrl.step(t, y)
        if t < 2e-6:  # off: no force, the estimate stays zero
            assert not force.any() and not ctrl.x_hat.any()
        elif k == 30:  # first sample of the second stage: it starts from the first one's estimate
            assert ctrl.active == 1 and before.any()
            np.testing.assert_allclose(force, -(before @ nominal.K.T) @ _mid_rotation(nominal, t, fs).T,
                                       rtol=1e-9)
    with pytest.raises(ConfigError, match="theta0"):
        ScheduledLqgController([(0.0, first), (1e-6, RotatingLqgController(nominal, fs, eq, n,
                                                                            theta0_rad=0.1))], on_s=0.0)


def _mid_rotation(design, t, fs):
    from saddlectl.frames import rotation

    return rotation(design.omega_rad_s * (t + 0.5 / fs))


def test_sampled_schedule_follows_the_sampled_prediction(quantum):
    """300 particles on the linear plant from 1e4 times the stationary state, fast filter for 3 us
    then the nominal design, run at 10 MHz: the ensemble position variances at 6 us against the
    exact covariance of the sampled loop (:func:`sampled_closed_loop_transient`). The ensemble
    variance has a relative sigma sqrt(2/300) = 8 %: 4 sigma = 33 %. At 10 MHz the fast filter's
    poles are not slow against the samples (|lambda| h up to 0.82), and the continuous prediction
    is 47 % low in z at 6 us: the test asserts the sampled prediction differs from it by more
    than the tolerance, so comparing with the continuous one would fail."""
    model, w0, nominal = quantum
    fast = design_lti_lqg(model, w0, input_weight=0.1, filter_noise_factor=100.0)
    eq, fs, n = np.asarray(model.equilibrium_state, float), 10e6, 300
    p0 = 1e4 * nominal.closed_loop_covariance()[:6, :6]
    rng = np.random.default_rng(5)
    x_rot = rng.multivariate_normal(np.zeros(6), p0, size=n)
    initial = eq + x_rot @ frame_transform(0.0, w0).T
    ctrl = ScheduledLqgController([(0.0, RotatingLqgController(fast, fs, eq[:3], n)),
                                   (3e-6, RotatingLqgController(nominal, fs, eq[:3], n))], on_s=0.0)
    ds = simulate(model, omega=w0, duration_s=6e-6, dt_s=1e-9, n_particles=n, seed=4,
                  plant="linear", initial=initial, controller=ctrl, sample_rate_hz=fs, save_every=1000)
    rot = to_rotating_frame(ds)
    measured = np.mean((rot["position"].values[-1] - eq[:3]) ** 2, axis=0)
    stages = [(0.0, fast), (3e-6, nominal)]
    predicted = np.diag(sampled_closed_loop_transient(stages, p0, [6e-6], model=model,
                                                      sample_rate_hz=fs)[0])[:3]
    np.testing.assert_array_less(np.abs(measured / predicted - 1), 0.33)
    continuous = np.diag(closed_loop_transient(stages, p0, [6e-6])[0])[:3]
    assert abs(predicted[2] / continuous[2] - 1) > 0.33
    # and the prediction differs from the free (no feedback) propagation: the test can fail
    free = closed_loop_transient([(0.0, nominal)], p0, [0.0])[0]
    assert np.all(np.abs(np.diag(free)[:3] / predicted - 1) > 0.33)


def test_exceedance_is_the_largest_escape_probability_over_time():
    covs = np.zeros((3, 6, 6))
    for i, s in enumerate((1.0, 3.0, 2.0)):
        covs[i, 0, 0], covs[i, 1, 1] = s**2, (0.1 * s) ** 2
    got = exceedance(covs, [0.0, 2.0, 50.0])
    assert got[0] == 1.0 and got[2] < 1e-12
    assert got[1] == pytest.approx(float(transverse_escape_probability(9.0, 0.0, 0.09, 2.0)), rel=1e-12)
    # rank one: max_t P(|r(t)| > R) is P(max_t |r(t)| > R), checked by sampling r(t) = a g(t)
    a = np.random.default_rng(2).standard_normal(200_000)
    assert np.mean(np.abs(a) * 3.0 > 2.0) == pytest.approx(
        float(exceedance(covs[:, :, :] * np.array([1, 0, 0, 0, 0, 0])[None, :, None]
                         * np.array([1, 0, 0, 0, 0, 0])[None, None, :], [2.0])[0]), abs=0.004)
