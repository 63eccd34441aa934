"""Tests of the LTV MPC of the feedback forces (:mod:`saddlectl.control.mpc`) and its sampled plant
(:func:`saddlectl.linear.sampled.sampled_lab_plant`).

Setup: ``models/paper_feedback.yaml`` (1e-5 mbar, detection efficiencies 1 %, 1 %, 0.1 %), controller
at 10 MHz, initial state the stationary LQG state of the rotating trap at 1.5 Omega_c. The
closed-loop test holds the saddle at rest (Omega = 0: the lab x axis is inverted, kappa =
8.65e5 /s) for 5 us with feedback throughout, on the linear plant with a 2 ns integrator step.
"""

from __future__ import annotations

import dataclasses
import math
import re
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from testkit import MODELS, ROOT

from saddlectl import load_model
from saddlectl.control import mpc
from saddlectl.errors import ConfigError
from saddlectl.linear.gaussian import LinearGaussianModel
from saddlectl.linear.sampled import sampled_lab_plant
from saddlectl.protocols.gaussian import initial_covariance
from saddlectl.protocols.protocol import Protocol
from saddlectl.simulator.core import simulate

FS = 10e6
SLEW = 1e13  # rad/s^2


@pytest.fixture(scope="module")
def lgm():
    return LinearGaussianModel(load_model(MODELS / "paper_feedback.yaml"))


@pytest.fixture(scope="module")
def omega_c(lgm):
    return lgm.model.omega_c_closed_form()


@pytest.fixture(scope="module")
def cov0(lgm, omega_c):
    return initial_covariance(lgm, 1.5 * omega_c, kind="lqg")


@pytest.fixture(scope="module")
def ramp(omega_c):
    """2 Omega_c for 1 us, linear stop over 2 us, feedback until 2.5 us."""
    return Protocol(np.array([0.0, 1e-6, 3e-6]), np.array([2 * omega_c, 2 * omega_c, 0.0]),
                    omega_max_rad_s=3 * omega_c, slew_limit_rad_s2=SLEW,
                    feedback_windows_s=((0.0, 2.5e-6),))


def rest(omega_c, duration_s, windows=()):
    return Protocol.switching([0.0], [duration_s], slew_limit_rad_s2=SLEW,
                              omega_max_rad_s=3 * omega_c, feedback_windows_s=windows)


def reference_sample(lgm, protocol, t0, h):
    """(Ad, Bd, Qd) over [t0, t0 + h] from DOP853 (rtol 1e-13) of the same linear ODE."""
    w = lgm.series.rate_scale_rad_s
    d = np.array([1.0, 1.0, 1.0, w, w, w])
    u0 = lgm.mass_kg * w**2
    q_s = lgm.noise / np.outer(d, d) / w
    q_norm = np.max(np.abs(q_s))
    b_s = lgm.input_matrix / d[:, None] * u0 / w

    def rhs(ts, y):
        jac = lgm.A(protocol.theta(t0 + ts / w)) / d[:, None] * d[None, :] / w
        phi, gam, q = y[:36].reshape(6, 6), y[36:54].reshape(6, 3), y[54:].reshape(6, 6)
        return np.concatenate([(jac @ phi).ravel(), (jac @ gam + b_s).ravel(),
                               (jac @ q + q @ jac.T + q_s / q_norm).ravel()])

    y0 = np.concatenate([np.eye(6).ravel(), np.zeros(18 + 36)])
    y = solve_ivp(rhs, (0.0, w * h), y0, method="DOP853", rtol=1e-13, atol=1e-16).y[:, -1]
    return (y[:36].reshape(6, 6) * d[:, None] / d[None, :], y[36:54].reshape(6, 3) * d[:, None] / u0,
            y[54:].reshape(6, 6) * q_norm * np.outer(d, d))


def plant_errors(lgm, protocol, substeps, samples=(0, 5, 12, 19)):
    plant = sampled_lab_plant(lgm, protocol.drive, FS, 20, substeps=substeps)
    errors = []
    for k in samples:
        ref = reference_sample(lgm, protocol, plant.times_s[k], plant.sample_period_s)
        got = (plant.A_d[k], plant.B_d[k], plant.W_d[k])
        w = lgm.series.rate_scale_rad_s
        d = np.array([1.0, 1.0, 1.0, w, w, w])
        scales = (d[:, None] / d[None, :], d[:, None] * np.ones(3), np.outer(d, d))
        errors.append([np.linalg.norm((g - r) / s) / np.linalg.norm(r / s)
                       for g, r, s in zip(got, ref, scales, strict=True)])
    return np.max(errors, axis=0)


def test_sampled_plant_matches_fine_integration(lgm, ramp):
    # theta turns by up to 2 Omega_c / fs = 0.35 rad per sample; midpoint exponentials, 2nd order
    err8 = plant_errors(lgm, ramp, 8)
    err16 = plant_errors(lgm, ramp, 16)
    print(f"relative error of (Ad, Bd, Qd), 8 substeps: {err8}, 16 substeps: {err16}")
    assert np.all(err8 < 5e-5)
    assert np.all((err8 / err16 > 3.5) & (err8 / err16 < 4.5))  # second order


def test_sampled_plant_exact_at_rest(lgm, omega_c):
    err = plant_errors(lgm, rest(omega_c, 3e-6), 1, samples=(0, 7))
    assert np.all(err < 1e-9)


@pytest.mark.parametrize(("substeps", "tol"), [(1, 1e-9), (32, 1e-5)])
def test_prediction_without_feedback_is_the_lyapunov_propagation(lgm, omega_c, ramp, cov0, substeps,
                                                                 tol):
    protocol = rest(omega_c, 3e-6) if substeps == 1 else Protocol(
        ramp.times_s, ramp.omega_rad_s, omega_max_rad_s=ramp.omega_max_rad_s,
        slew_limit_rad_s2=SLEW)
    pred = mpc.predict_closed_loop(lgm, protocol, mpc.MpcSettings(), cov0, 30, substeps=substeps)
    _, ref = lgm.propagate(protocol, np.arange(31) / FS, cov0, rtol=1e-12)
    s = np.sqrt(np.einsum("kii->ki", ref))
    err = np.max(np.abs(pred - ref) / (s[:, :, None] * s[:, None, :]))
    print(f"max |dP_ij| / sqrt(P_ii P_jj) over 30 samples, {substeps} substeps: {err:.2e}")
    assert err < tol


def test_unconstrained_qp_is_the_riccati_law(lgm, ramp, cov0):
    settings = mpc.MpcSettings(force_limit_N=1e-12, position_limit_m=1e-8)  # never active
    ctrl = mpc.MpcController(lgm, ramp, settings, 1, cov0)
    rng = np.random.default_rng(1)
    chol = np.linalg.cholesky(cov0)
    worst = 0.0
    for k in (0, 9, 14, 17, 22, 24):  # constant Omega, the ramp, horizons across the window's end
        x0 = chol @ rng.normal(size=6)
        u = ctrl.solve(k, x0)
        expected = -ctrl.gains[k] @ x0
        worst = max(worst, np.linalg.norm(u - expected) / np.linalg.norm(expected))
    print(f"QP first input vs -K_k x0: {worst:.1e} relative")
    assert worst < 1e-6
    assert ctrl.statuses["certified"] == 6  # the condensed path: the unconstrained optimum is feasible
    reference = mpc.MpcController(lgm, ramp, dataclasses.replace(settings, qp="cvxpy"), 1, cov0)
    for k in (0, 14, 24):
        x0 = chol @ rng.normal(size=6)
        np.testing.assert_allclose(reference.solve(k, x0), -ctrl.gains[k] @ x0, rtol=1e-6)
    assert reference.statuses["optimal"] == 3
    assert np.all(ctrl.gains[ramp.feedback_on(ctrl.plant.times_s) == 0] == 0)


def test_force_limit_is_respected(lgm, omega_c, cov0):
    limit = 2e-16
    protocol = rest(omega_c, 1e-6, ((0.0, 1e-6),))
    ctrl = mpc.MpcController(lgm, protocol, mpc.MpcSettings(force_limit_N=limit, horizon=8), 4, cov0)
    ctrl.reset()
    rng = np.random.default_rng(2)
    y = lgm.equilibrium[:3] + rng.normal(size=(4, 3)) * 3e-10
    y[2] = np.nan  # an escaped particle
    forces = np.array([ctrl.step(k / FS, y) for k in range(4)])
    assert np.all(np.abs(forces) <= limit)
    assert np.all(forces[:, 2] == 0)
    assert ctrl.active_force_fraction > 0.5
    assert len(ctrl.solve_times_s) == 12
    with pytest.raises(ConfigError, match="sample period"):
        ctrl.step(10 / FS, y)


def test_runaway_state_gets_a_bounded_force(lgm, omega_c, cov0):
    """A particle far beyond what the limit can hold (scaled QP data ~1e8 and more): the controller
    still returns a finite force within the limit (QP solution or the clipped linear fallback)."""
    limit = 2e-15
    protocol = rest(omega_c, 1e-6, ((0.0, 1e-6),))
    ctrl = mpc.MpcController(lgm, protocol, mpc.MpcSettings(force_limit_N=limit, horizon=8), 1, cov0)
    for scale in (1e-9, 1e-6, 1e-3):
        force = ctrl.solve(0, np.array([scale, -scale, 0.0, 0.0, 0.0, 0.0]))
        assert np.all(np.isfinite(force)) and np.all(np.abs(force) <= limit)
        assert np.abs(force[0]) == pytest.approx(limit, rel=1e-6)  # pushes back as hard as it can
    assert len(ctrl.solve_times_s) == 3


@pytest.mark.parametrize("bad", [
    {"horizon": 0}, {"sample_rate_hz": 0.0}, {"force_limit_N": -1e-15}, {"force_limit_N": math.inf},
    {"position_limit_m": 0.0},
    {"input_weight": 0.0}, {"position_weight": -1.0}, {"slack_weight": math.inf},
])
def test_bad_settings(bad):
    with pytest.raises(ConfigError, match="mpc"):
        mpc.MpcSettings(**bad)


def test_bad_controller_inputs(lgm, ramp, cov0):
    with pytest.raises(ConfigError, match="solver"):
        mpc.MpcController(lgm, ramp, mpc.MpcSettings(solver="NOPE"), 2, cov0)
    with pytest.raises(ConfigError, match="covariance0"):
        mpc.MpcController(lgm, ramp, mpc.MpcSettings(), 2, np.zeros((6, 6)))
    with pytest.raises(ConfigError, match="substeps"):
        sampled_lab_plant(lgm, ramp.drive, FS, 10, substeps=0)


def test_mpc_holds_the_inverted_axis_on_the_simulator(lgm, omega_c, cov0):
    duration, dt, n = 5e-6, 2e-9, 48
    n_samples = round(duration * FS)
    protocol = rest(omega_c, duration, ((0.0, duration),))
    settings = mpc.MpcSettings(force_limit_N=1e-13)
    initial = lgm.sample_initial_states(cov0, n, seed=3)
    runs = {}
    for name, ctrl in (("mpc", mpc.MpcController(lgm, protocol, settings, n, cov0)), ("open", None)):
        ds = simulate(lgm.model, omega=protocol.schedule, duration_s=duration, dt_s=dt, n_particles=n,
                      seed=5, plant="linear", save_every=round(1 / (FS * dt)), initial=initial,
                      controller=ctrl, sample_rate_hz=FS if ctrl else None)
        assert bool(ds["survived"].all())
        runs[name] = (ds["position"].values[-1] - lgm.equilibrium[:3]).std(axis=0, ddof=1), ctrl
    std_mpc, ctrl = runs["mpc"]
    std_open, _ = runs["open"]
    pred = mpc.predict_closed_loop(lgm, protocol, settings, cov0, n_samples)
    pred_std = np.sqrt(np.einsum("kii->ki", pred)[:, :3])
    _, free = lgm.propagate(protocol, [0.0, duration], cov0)
    free_std = np.sqrt(np.diag(free[-1])[:3])
    sigma = 1 / math.sqrt(2 * n)
    print(f"MC / predicted std (x, y, z): closed loop {std_mpc / pred_std[-1]}, open loop "
          f"{std_open / free_std} (sigma {sigma:.3f}); x std: closed {std_mpc[0]:.3g} m, open "
          f"{std_open[0]:.3g} m; median solve {np.median(ctrl.solve_times_s) * 1e3:.2f} ms")
    assert ctrl.statuses["certified"] == n * n_samples  # no constraint active: certified optima
    assert ctrl.active_force_fraction == 0.0  # the prediction is the unconstrained law
    assert np.all(np.abs(std_mpc / pred_std[-1] - 1) < 4 * sigma)
    assert np.all(np.abs(std_open / free_std - 1) < 4 * sigma)
    # open loop: x = x0 cosh(kappa t) + vx0 sinh(kappa t) / kappa grows by e^(kappa t) / 2
    kappa = lgm.inverted_rate_per_s()
    start = math.sqrt(cov0[0, 0] + cov0[3, 3] / kappa**2 + 2 * cov0[0, 3] / kappa)
    assert free_std[0] == pytest.approx(0.5 * math.exp(kappa * duration) * start, rel=0.05)
    # closed loop: bounded (a 4x longer window reaches a stationary spread within 5 % of the
    # spread at 5 us) and well below the free expansion
    long = rest(omega_c, 4 * duration, ((0.0, 4 * duration),))
    x_std = np.sqrt(mpc.predict_closed_loop(lgm, long, settings, cov0, 4 * n_samples)[:, 0, 0])
    assert abs(x_std[3 * n_samples] / x_std[2 * n_samples] - 1) < 1e-4
    assert abs(x_std[2 * n_samples] / pred_std[-1, 0] - 1) < 0.05
    assert std_mpc[0] < 0.25 * std_open[0]


def test_benchmark_runs_and_prints_its_ratio_line():
    """The MPC benchmark, run as a script on a tiny ensemble, ends with its contract line."""
    bench = ROOT / "benchmarks" / "bench_mpc.py"
    done = subprocess.run([sys.executable, str(bench), "--particles", "2", "--duration-us", "0.3"],
                          capture_output=True, text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr
    assert re.match(r"^ratio: [0-9.]+x", done.stdout.strip().splitlines()[-1]), done.stdout


def test_condensed_path_equals_the_cvxpy_path_with_active_constraints(lgm, omega_c, cov0):
    """Force limit and soft position limit active: the ensemble's condensed solve (certificates and
    Clarabel on the uncondensed QP) gives the cvxpy formulation's first inputs to 1e-6 (both at
    Clarabel tolerances 1e-10; at the default 1e-8 these heavily constrained states' inputs differ
    by up to 6e-5)."""
    protocol = rest(omega_c, 1e-6, ((0.0, 1e-6),))
    settings = mpc.MpcSettings(force_limit_N=2e-16, position_limit_m=2e-10, horizon=8, tolerance=1e-10)
    fast = mpc.MpcController(lgm, protocol, settings, 12, cov0)
    slow = mpc.MpcController(lgm, protocol, dataclasses.replace(settings, qp="cvxpy"), 1, cov0)
    chol = np.linalg.cholesky(cov0)
    rng = np.random.default_rng(7)
    for k in (0, 3, 7):
        x0 = (chol @ rng.normal(size=(6, 12))).T * np.linspace(0.1, 3.0, 12)[:, None]
        forces = fast.solve_batch(k, x0)
        expected = np.array([slow.solve(k, x) for x in x0])
        scale = np.max(np.abs(expected), axis=1, keepdims=True)
        assert np.max(np.abs(forces - expected) / scale) < 1e-6
    assert fast.statuses["certified"] > 0 and fast.statuses["Solved"] > 0
    assert sum(fast.statuses.values()) == 36 and len(fast.solve_times_s) == 36
