"""Rotation protocols: constraints, AOM waveforms, linear-Gaussian prediction, optimisers."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from scipy import linalg
from testkit import MODELS

from saddlectl.errors import ConfigError
from saddlectl.frames import frame_transform
from saddlectl.io.waveforms import read_waveform, read_waveform_metadata
from saddlectl.linear.gaussian import LinearGaussianModel, free_jacobian
from saddlectl.model import load_model
from saddlectl.protocols.coherence import propagate_coherence
from saddlectl.protocols.gaussian import (
    ExpansionObjective,
    expansion_metrics,
    initial_covariance,
    objective_value,
    transverse_escape_probability,
)
from saddlectl.protocols.optimal import (
    MAX_PHASE_STEP,
    RAMP_TOLERANCE,
    CovarianceIntegrator,
    ProblemSetup,
    optimal_ramp,
    optimal_switching,
    orientation_targets,
)
from saddlectl.protocols.protocol import Protocol
from saddlectl.verification.protocols import verify

SLEW = 1e12


@pytest.fixture(scope="module")
def feedback_model():
    return load_model(MODELS / "paper_feedback.yaml")


@pytest.fixture(scope="module")
def lgm(feedback_model):
    return LinearGaussianModel(feedback_model)


@pytest.fixture(scope="module")
def omega_c(feedback_model):
    return feedback_model.omega_c_closed_form()


def stop(omega0, hold, total, **kw):
    return Protocol.switching([omega0, 0.0], [hold, total - hold - omega0 / SLEW], SLEW,
                              omega_max_rad_s=2 * omega0, **kw)


# ---------------------------------------------------------------------- protocol object
def test_stop_time_light_on_and_the_record_round_trip():
    """The knot after the last moving one; the light on to T keeps the knots; a record rebuilds it."""
    w = 3e6
    pr = Protocol.switching([w, 0.5 * w, 0.0], [1e-6, 1e-6, 4e-6], SLEW, omega_max_rad_s=2 * w,
                            theta0_rad=0.3, light_off_s=6e-6, label="switching, light off at 6 us",
                            feedback_windows_s=((0.0, 1e-6),), force_limit_N=1e-15)
    assert pr.stop_time_s == pytest.approx(2e-6 + w / SLEW, rel=1e-12)  # 1 + 1 us dwell + both switches
    at_rest = Protocol(np.array([0.0, 1e-6]), np.zeros(2), omega_max_rad_s=w, slew_limit_rad_s2=SLEW)
    assert at_rest.stop_time_s == 0.0
    lit = pr.light_on()
    assert lit.light_off_s is None and lit.label == "switching, light on"
    np.testing.assert_array_equal(lit.omega_rad_s, pr.omega_rad_s)
    back = Protocol.from_record(pr.as_record())
    for name in ("times_s", "omega_rad_s"):
        np.testing.assert_array_equal(getattr(back, name), getattr(pr, name))
    for name in ("omega_max_rad_s", "slew_limit_rad_s2", "theta0_rad", "feedback_windows_s", "force_limit_N",
                 "label", "light_off_s"):
        assert getattr(back, name) == getattr(pr, name), name
    t = np.linspace(0.0, pr.duration_s, 7)
    np.testing.assert_array_equal(back.theta(t), pr.theta(t))
    np.testing.assert_array_equal(back.power_scale(t), pr.power_scale(t))


def test_switching_knots_and_theta(omega_c):
    w0 = 1.5 * omega_c
    pr = stop(w0, 2e-6, 10e-6)
    assert pr.times_s == pytest.approx([0, 2e-6, 2e-6 + w0 / SLEW, 10e-6])
    assert pr.max_abs_domega_dt == pytest.approx(SLEW)
    # theta(T): hold plus the triangle of the ramp
    assert pr.final_theta_rad == pytest.approx(w0 * 2e-6 + 0.5 * w0 * w0 / SLEW, rel=1e-12)
    assert pr.violations() == []


@pytest.mark.parametrize("change, message", [
    (dict(omega=[1e6, 0.0], t=1e-8), "slew"),
    (dict(windows=((0.0, 2.0),)), "feedback window"),
])
def test_check_names_the_violated_constraint(change, message):
    t_end = change.get("t", 1e-5)
    pr = Protocol(np.array([0.0, t_end]), np.array(change.get("omega", [1e6, 0.0])),
                  omega_max_rad_s=2e6, slew_limit_rad_s2=SLEW,
                  feedback_windows_s=change.get("windows", ()))
    with pytest.raises(ConfigError, match=message):
        pr.check()


@pytest.mark.parametrize("omega, message", [([1e6, -1e3], "got -1000 rad/s"),
                                            ([1e6, 3e6], "got 3e+06 rad/s")])
def test_omega_outside_its_own_range_is_refused_at_construction(omega, message):
    with pytest.raises(ConfigError, match=r"omega_rad_s: .* outside \[0, omega_max_rad_s\]") as info:
        Protocol(np.array([0.0, 1e-5]), np.array(omega), omega_max_rad_s=2e6, slew_limit_rad_s2=SLEW)
    assert message in str(info.value)


def test_waveform_export_roundtrip_and_constraints(tmp_path, omega_c):
    pr = stop(1.5 * omega_c, 1.3e-6, 8e-6, feedback_windows_s=((0.0, 3e-6),))
    for fmt in ("csv", "npz"):
        wave = read_waveform(pr.export_waveform(tmp_path / f"w.{fmt}", sample_rate_hz=50e6))
        t = wave["time_s"]
        # the shift of l = +-2 is +-Omega/pi and the exported phase is its integral (x 2 pi)
        assert wave["shift_l_plus2_hz"] == pytest.approx(pr.omega(t) / math.pi, rel=1e-12, abs=1e-6)
        assert wave["shift_l_minus2_hz"] == pytest.approx(-pr.omega(t) / math.pi, rel=1e-12,
                                                          abs=1e-6)
        phase = 2 * math.pi * np.concatenate([[0.0], np.cumsum(
            np.diff(t) * 0.5 * (wave["shift_l_plus2_hz"][1:] + wave["shift_l_plus2_hz"][:-1]))])
        # trapezoids are exact on the knots and within the sampling error elsewhere
        assert np.max(np.abs(phase - wave["phase_l_plus2_rad"])) < 1e-6
        assert wave["phase_l_plus2_rad"][-1] == pytest.approx(2 * pr.final_theta_rad, rel=1e-9)
        # constraints hold in the exported samples
        slope = np.abs(np.diff(wave["omega_rad_s"]) / np.diff(t))
        assert slope.max() <= pr.slew_limit_rad_s2 * (1 + 1e-6)
        assert wave["omega_rad_s"].min() >= 0 and wave["omega_rad_s"].max() <= pr.omega_max_rad_s
        # linear interpolation of the samples reproduces Omega(t) (knots included)
        probe = np.random.default_rng(0).uniform(0, pr.duration_s, 200)
        assert np.interp(probe, t, wave["omega_rad_s"]) == pytest.approx(pr.omega(probe), rel=1e-9)
        assert wave["feedback_on"][t < 3e-6].all() and not wave["feedback_on"][t > 3e-6].any()


def test_export_refuses_a_violating_protocol(tmp_path):
    pr = Protocol(np.array([0.0, 1e-8]), np.array([1e6, 0.0]), omega_max_rad_s=2e6,
                  slew_limit_rad_s2=SLEW)
    with pytest.raises(ConfigError, match="slew"):
        pr.export_waveform(tmp_path / "w.csv")
    assert not (tmp_path / "w.csv").exists()


def test_light_off_reaches_the_drive_and_the_constraints(omega_c):
    pr = stop(1.5 * omega_c, 1.3e-6, 8e-6, light_off_s=5.25e-6)
    assert pr.drive.power_off_s == 5.25e-6 and pr.violations() == []
    t = np.array([0.0, 5.2e-6, np.nextafter(5.25e-6, 0), 5.25e-6, 7e-6, 9e-6])
    np.testing.assert_array_equal(pr.power_scale(t), [1, 1, 1, 0, 0, 0])
    assert "light off at t >= 5.25e-06 s" in pr.drive.description
    assert stop(1.5 * omega_c, 1.3e-6, 8e-6).drive.power_off_s is None
    for bad in (-1e-7, 8.1e-6):
        with pytest.raises(ConfigError, match=r"light-off time light_off_s = .* is not inside \[0, T\]"):
            dataclasses.replace(pr, light_off_s=bad).check()
    for bad in (math.nan, "5 us", True):
        with pytest.raises(ConfigError, match=r"light_off_s: got .*, expected a finite time in \[0, T\]"):
            dataclasses.replace(pr, light_off_s=bad)
    # light off at t = 0 and at T are admissible
    assert dataclasses.replace(pr, light_off_s=0).violations() == []
    assert dataclasses.replace(pr, light_off_s=8e-6).violations() == []


def test_waveform_power_column_steps_at_the_light_off(tmp_path, omega_c):
    """The AOM amplitude: 1 up to t_off, 0 from t_off on, the step included (CSV and NPZ)."""
    off = 5.2537e-6  # between two samples of the 50 MHz grid
    pr = stop(1.5 * omega_c, 1.3e-6, 8e-6, light_off_s=off)
    lit = stop(1.5 * omega_c, 1.3e-6, 8e-6)
    assert np.all(lit.waveform(50e6)["power_scale"] == 1.0)
    assert math.isnan(lit.waveform_metadata()["light_off_s"])
    probe = np.sort(np.r_[np.random.default_rng(1).uniform(0, pr.duration_s, 400), off,
                          off - 1e-10, off + 1e-12])
    for fmt in ("csv", "npz"):
        path = pr.export_waveform(tmp_path / f"w.{fmt}", sample_rate_hz=50e6)
        wave = read_waveform(path)
        t, power = wave["time_s"], wave["power_scale"]
        assert np.all(np.diff(t) > 0)
        i = int(np.searchsorted(t, off))
        assert t[i] == pytest.approx(off, rel=1e-14) and power[i] == 0.0 and power[i - 1] == 1.0
        assert off - t[i - 1] == pytest.approx(1e-3 / 50e6, rel=1e-6)  # the step: 1/1000 sample
        assert np.all(power[:i] == 1.0) and np.all(power[i:] == 0.0)
        # linear interpolation reproduces the switch-off (outside the 20 ps of the step)
        np.testing.assert_array_equal(np.interp(probe, t, power), pr.power_scale(probe))
        assert np.interp(probe, t, wave["omega_rad_s"]) == pytest.approx(pr.omega(probe), rel=1e-9)
        meta = read_waveform_metadata(path)
        assert meta["light_off_s"] == pytest.approx(off, rel=1e-12)
        assert meta["final_theta_rad"] == pytest.approx(pr.final_theta_rad, rel=1e-11)
        assert math.isnan(meta["force_limit_N"])
    meta = read_waveform_metadata(lit.export_waveform(tmp_path / "lit.csv", sample_rate_hz=50e6))
    assert math.isnan(meta["light_off_s"])


# ---------------------------------------------------------------------- escape probability
def test_escape_probability_isotropic_closed_form():
    for s2, r in ((1.0, 2.0), (4.0, 0.5), (1e-16, 3e-8)):
        assert transverse_escape_probability(s2, 0.0, s2, r) == pytest.approx(
            math.exp(-r * r / (2 * s2)), rel=1e-12)


@pytest.mark.parametrize("cov", [[[4.0, 1.9], [1.9, 1.0]], [[1.0, 0.0], [0.0, 1e-8]],
                                 [[2.5e-15, 4e-19], [4e-19, 1e-21]]])
def test_escape_probability_against_sampling(cov):
    cov = np.array(cov)
    radius = 2.0 * math.sqrt(cov[0, 0])
    n = 1_000_000
    x = np.random.default_rng(5).multivariate_normal([0, 0], cov, size=n)
    frac = np.mean((x**2).sum(1) > radius**2)
    p = transverse_escape_probability(cov[0, 0], cov[0, 1], cov[1, 1], radius)
    sigma = math.sqrt(p * (1 - p) / n)
    assert abs(frac - p) < 4 * sigma  # 4 sigma, fixed seed


# ---------------------------------------------------------------------- linear-Gaussian model
def test_inverted_axis_turns_with_the_saddle(lgm):
    phi0 = lgm.inverted_axis_angle(0.0)
    for theta in (0.3, 1.2, 2.9, 4.0):
        assert math.remainder(lgm.inverted_axis_angle(theta) - theta - phi0, math.pi) == \
            pytest.approx(0.0, abs=1e-9)
    # the inverted rate is the square root of the negative stiffness of the field
    k = np.linalg.eigvalsh(lgm.A(np.asarray(0.0))[3:5, :2])
    assert lgm.inverted_rate_per_s() == pytest.approx(math.sqrt(k.max()), rel=1e-12)


def test_propagation_at_constant_omega_equals_rotating_frame_solution(lgm, feedback_model,
                                                                       omega_c):
    """Lab-frame differential Lyapunov vs the exact rotating-frame solution (Van Loan)."""
    w = 1.5 * omega_c
    pr = Protocol(np.array([0.0, 4e-6]), np.array([w, w]), omega_max_rad_s=2 * w,
                  slew_limit_rad_s2=SLEW, theta0_rad=0.4)
    p0 = initial_covariance(lgm, w, theta_rad=0.4)
    times = np.array([0.0, 1.3e-6, 4e-6])
    _, covs = lgm.propagate(pr, times, p0)
    a, _ = feedback_model.rotating_frame_matrices(w)
    t0 = frame_transform(0.4, w)
    p0_rot = np.linalg.solve(t0, np.linalg.solve(t0, p0).T)
    for t, p in zip(times, covs, strict=True):
        theta = 0.4 + w * t
        # rotating-frame noise: R' Q R averaged is exact only for isotropic noise, so use the
        # time-dependent rotation through a fine Van Loan product instead of the average
        phi = linalg.expm(a * t)
        noise = np.zeros((6, 6))
        grid = np.linspace(0.0, t, 401)
        for s0, s1 in itertools.pairwise(grid):
            s = 0.5 * (s0 + s1)
            ts = frame_transform(0.4 + w * s, w)
            q_rot = np.linalg.solve(ts, np.linalg.solve(ts, lgm.noise).T)
            f = linalg.expm(a * (t - s))
            noise += f @ q_rot @ f.T * (s1 - s0)
        expect_rot = phi @ p0_rot @ phi.T + noise
        tt = frame_transform(theta, w)
        expect = tt @ expect_rot @ tt.T
        scale = np.sqrt(np.outer(np.diag(expect), np.diag(expect)))
        assert np.max(np.abs(p - expect) / scale) < 1e-6


def test_propagation_at_rest_equals_matrix_exponential(lgm):
    pr = Protocol(np.array([0.0, 6e-6]), np.array([0.0, 0.0]), omega_max_rad_s=1e6,
                  slew_limit_rad_s2=SLEW, theta0_rad=1.1)
    p0 = np.diag([1e-22, 2e-22, 3e-22, 1e-10, 2e-10, 1e-10])
    _, covs = lgm.propagate(pr, [6e-6], p0)
    a = lgm.A(np.asarray(1.1))
    n = 6
    big = np.zeros((2 * n, 2 * n))
    big[:n, :n] = -a * 6e-6
    big[:n, n:] = lgm.noise * 6e-6
    big[n:, n:] = a.T * 6e-6
    e = linalg.expm(big)
    phi = e[n:, n:].T
    expect = phi @ p0 @ phi.T + phi @ e[:n, n:]
    scale = np.sqrt(np.outer(np.diag(expect), np.diag(expect)))
    assert np.max(np.abs(covs[-1] - expect) / scale) < 1e-7


def test_released_propagation_matches_the_coherence_propagation_with_a_break(lgm, omega_c):
    """propagate of a released protocol (two pieces) against propagate_coherence with the same
    Jacobian, noise and break: the same covariances to 1e-8 of sqrt(P_ii P_jj)."""
    w0 = 1.5 * omega_c
    off = 3.7e-6
    pr = stop(w0, 1.0e-6, 8e-6, light_off_s=off)
    p0 = initial_covariance(lgm, w0)
    times = np.linspace(0.0, 9e-6, 19)  # beyond T too
    covs = lgm.propagate(pr, times, p0).covariances
    free = free_jacobian(lgm.model.damping_rate_per_s)
    ref = propagate_coherence(lambda t: lgm.A(pr.theta(t)) if t < off else free, times, p0,
                              mass_kg=lgm.mass_kg, noise=lambda t: lgm.noise if t < off else lgm.gas_noise,
                              fastest_rate_rad_s=2 * w0 + lgm.series.rate_scale_rad_s, breaks_s=[off])
    d = np.sqrt(np.einsum("tii->ti", ref.covariances))
    assert np.max(np.abs(covs - ref.covariances) / (d[:, :, None] * d[:, None, :])) < 1e-8
    # the release matters: with the light on the covariance at T differs at order 1
    lit = lgm.propagate(stop(w0, 1.0e-6, 8e-6), times, p0).covariances
    assert np.max(np.abs(lit[-1] - covs[-1]) / (d[-1][:, None] * d[-1][None, :])) > 0.1


def test_light_off_from_the_start_is_free_flight(lgm):
    """Light off at t = 0: the exact free-particle solution (Van Loan), gas noise only."""
    pr = Protocol(np.array([0.0, 6e-6]), np.array([1e6, 0.0]), omega_max_rad_s=1e6,
                  slew_limit_rad_s2=SLEW, light_off_s=0.0)
    p0 = np.diag([1e-22, 2e-22, 3e-22, 1e-10, 2e-10, 1e-10])
    t = 6e-6
    _, covs = lgm.propagate(pr, [0.0, t], p0)
    a = free_jacobian(lgm.model.damping_rate_per_s)
    n = 6
    big = np.zeros((2 * n, 2 * n))
    big[:n, :n] = -a * t
    big[:n, n:] = lgm.gas_noise * t
    big[n:, n:] = a.T * t
    e = linalg.expm(big)
    phi = e[n:, n:].T
    expect = phi @ p0 @ phi.T + phi @ e[:n, n:]
    scale = np.sqrt(np.outer(np.diag(expect), np.diag(expect)))
    assert np.max(np.abs(covs[-1] - expect) / scale) < 1e-8
    # the recoil is gone (here 2 to 13 % of the force noise: the result differs by more than 1e-8)
    assert np.all(np.diag(lgm.gas_noise)[3:] < 0.99 * np.diag(lgm.noise)[3:])


def test_released_ensemble_flies_as_predicted(lgm, omega_c):
    """Full plant, 400 particles in the trap at 1.5 Omega_c, the light off at 1 us: free flight to
    5 us. The position spreads follow propagate of the released protocol at every snapshot within
    4 sigma (sigma = 1/sqrt(2 (n - 1)) = 3.5 %; measured 1.75 sigma at worst, std ratio at T 1.014,
    0.938, 0.999 in x, y, z); with the light on they would be 4 (x, y) and 1.7 (z) times smaller
    at T."""
    w = 1.5 * omega_c
    pr = Protocol(np.array([0.0, 5e-6]), np.array([w, w]), omega_max_rad_s=2 * w,
                  slew_limit_rad_s2=SLEW, light_off_s=1e-6)
    p0 = initial_covariance(lgm, w)
    check = verify(lgm, pr, p0, lambda ts: lgm.propagate(pr, ts, p0)[1], n_particles=400,
                   seed=3, dt_s=1e-9, plant="full", n_snapshots=10)
    ratio = check.std_ratio.values[1:]
    sigma = check.std_ratio_sigma.values[1:]
    assert np.all(np.abs(ratio - 1) < 4 * sigma)
    assert check.attrs["survival_fraction"] == 1.0
    lit = dataclasses.replace(pr, light_off_s=None)
    lit_std = np.sqrt(np.diag(lgm.propagate(lit, [5e-6], p0).covariances[0])[:3])
    final = check.simulated_std.values[-1]
    assert np.all(final / lit_std > 1 + 10 * sigma[-1])  # the test can tell the release apart


def test_linear_plant_ensemble_matches_propagation_through_a_stop(lgm, omega_c):
    """The simulator's linear plant (400 particles) against the differential Lyapunov equation."""
    w0 = 1.5 * omega_c
    pr = stop(w0, 1.0e-6, 6e-6)
    p0 = initial_covariance(lgm, w0)
    check = verify(lgm, pr, p0, lambda ts: lgm.propagate(pr, ts, p0)[1], n_particles=400,
                   seed=11, dt_s=1e-9, plant="linear", n_snapshots=12)
    ratio = check.std_ratio.values[1:]
    sigma = check.std_ratio_sigma.values[1:]
    assert np.all(np.abs(ratio - 1) < 4 * sigma)  # 4 sigma (sigma = 1/sqrt(2 (n - 1)) = 3.5 %)
    assert math.isnan(check.attrs["linear_failure_time_s"])
    assert check.attrs["survival_fraction"] == 1.0


# ---------------------------------------------------------------------- optimisers
@pytest.fixture(scope="module")
def setup(lgm, omega_c):
    w0 = 1.5 * omega_c
    return ProblemSetup(w0, 12e-6, 2 * omega_c, SLEW, initial_covariance(lgm, w0),
                        ExpansionObjective())


def test_two_level_switching_is_the_best_oriented_stop(lgm, setup):
    """With two levels the orientation leaves a discrete set of stops: check them all."""
    result = optimal_switching(lgm, setup, [setup.omega0_rad_s, 0.0], grid_points=8)
    w0 = setup.omega0_rad_s
    ramp = w0 / SLEW
    start = w0 * ramp / 2
    best = math.inf
    for target in orientation_targets(lgm, 0.0, start, start + w0 * (setup.duration_s - ramp)):
        pr = stop(w0, (target - start) / w0, setup.duration_s)
        _, covs = lgm.propagate(pr, [0.0, pr.duration_s], setup.covariance0)
        m = expansion_metrics(lgm, setup.objective, setup.covariance0, covs[-1], pr.final_theta_rad)
        if m["escape_probability"] <= setup.objective.escape_probability_max:
            best = min(best, m["objective_J"])
    assert result.metrics["objective_J"] == pytest.approx(best, abs=1e-6)
    assert abs(result.metrics["orientation_error_rad"]) < 1e-8
    # the optimiser's RK4 covariance agrees with the adaptive propagator
    assert result.solver_objective == pytest.approx(result.metrics["objective_J"], abs=1e-4)
    assert result.protocol.violations() == []


def test_optimal_ramp_from_switching_is_exact_warm_start_and_admissible(lgm, setup):
    """The ramp grid contains the switching knots, so the warm start is the switching protocol;
    the result satisfies the bounds, the stop and the orientation, and is no worse."""
    switching = optimal_switching(lgm, setup, [setup.omega0_rad_s, 0.0], grid_points=8)
    result = optimal_ramp(lgm, setup, intervals=8, initial=switching.protocol, max_iter=15,
                          rk4_step=0.3)
    assert result.initial_metrics["objective_J"] == pytest.approx(
        switching.metrics["objective_J"], abs=1e-9)
    pr = result.protocol
    assert pr.violations() == []
    assert pr.omega_rad_s[-1] == 0.0
    assert abs(result.metrics["orientation_error_rad"]) < 1e-6
    assert result.metrics["escape_probability"] <= setup.objective.escape_probability_max * 1.001
    assert result.metrics["objective_J"] <= switching.metrics["objective_J"] + 1e-6


def test_bad_levels_are_config_errors(lgm, setup):
    with pytest.raises(ConfigError, match="levels"):
        optimal_switching(lgm, setup, [setup.omega0_rad_s, 1e5])
    with pytest.raises(ConfigError, match="duration_s"):
        ProblemSetup(setup.omega0_rad_s, 1e-7, 2 * setup.omega0_rad_s, SLEW, setup.covariance0,
                     ExpansionObjective())


@pytest.mark.parametrize("exact_hessian", [False, True])
def test_optimal_ramp_meets_ipopt_tolerance(lgm, setup, exact_hessian):
    """Quasi-Newton and exact Hessians both certify a KKT point to RAMP_TOLERANCE from the
    switching warm start (a small, coarse problem; the study solves the same one, finer)."""
    switching = optimal_switching(lgm, setup, [setup.omega0_rad_s, 0.0], grid_points=8)
    result = optimal_ramp(lgm, setup, intervals=8, initial=switching.protocol, max_iter=500,
                          rk4_step=0.3, exact_hessian=exact_hessian)
    assert result.status == "Solve_Succeeded"
    assert result.kkt_residual <= RAMP_TOLERANCE
    assert result.protocol.violations() == []
    assert result.metrics["objective_J"] <= switching.metrics["objective_J"] + 1e-6


def test_optimiser_covariance_is_fourth_order(lgm, setup):
    """The optimisers' RK4 covariance converges at fourth order to the adaptive propagator; at
    the default sub-step (MAX_PHASE_STEP) J is off by a few 1e-3 (measured 3.4e-3 here)."""
    pr = stop(setup.omega0_rad_s, 3e-6, setup.duration_s)
    integ = CovarianceIntegrator(lgm, setup.covariance0)
    _, covs = lgm.propagate(pr, [0.0, pr.duration_s], setup.covariance0, rtol=1e-12)
    exact = objective_value(setup.objective, setup.covariance0, covs[-1])
    errors = []
    for step in (MAX_PHASE_STEP, MAX_PHASE_STEP / 2):
        state, theta = integ.initial_state(), 0.0
        for k in range(pr.times_s.size - 1):
            h = pr.times_s[k + 1] - pr.times_s[k]
            a, b = pr.omega_rad_s[k], pr.omega_rad_s[k + 1]
            n = math.ceil(h * (2 * setup.omega_max_rad_s + lgm.series.rate_scale_rad_s) / step)
            state = integ.advance(state, theta, a, (b - a) / h, h, max(n, 4))
            theta += 0.5 * h * (a + b)
        final = np.array(integ.covariance(state))
        errors.append(abs(objective_value(setup.objective, setup.covariance0, final) - exact))
    assert errors[0] < 1e-2
    assert 16 / 1.5 < errors[0] / errors[1] < 16 * 1.5

