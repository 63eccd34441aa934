"""Tests of the sampled-data lab-frame LQG (:mod:`saddlectl.control.sampled`, its plant
:mod:`saddlectl.linear.sampled` and :mod:`saddlectl.control.closed_loop`).

Setup: ``models/paper_feedback.yaml`` (only detection / recoil overrides, so every simulation uses the
same compiled linear-plant kernel), Omega = pi fs / N with fs = 10 MHz and N = 12 samples per
half-turn (Omega = 2.618e6 rad/s = 1.486 Omega_c), integrator step 10 ns (10 steps per sample).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import constants as sc
from scipy import linalg
from testkit import MODELS

from saddlectl import load_model
from saddlectl.control import closed_loop, sampled
from saddlectl.control.lqg import energy_weights
from saddlectl.control.sampled_controller import PeriodicLqgController
from saddlectl.errors import ConfigError, SolverError
from saddlectl.frames import frame_transform
from saddlectl.linear.sampled import discretize_lab_plant
from saddlectl.simulator.core import simulate

FS = 10e6
N = 12
OMEGA = math.pi * FS / N
DT = 1e-8
ANISOTROPIC = {"detection.efficiency.y": 0.001}  # S_imp,y / S_imp,x = 5 (recoil along y is 2x)
ISOTROPIC = {"detection.efficiency.x": 0.02, "forces.photon_recoil": False}  # S_imp,x = S_imp,y


@pytest.fixture(scope="module")
def feedback():
    return load_model(MODELS / "paper_feedback.yaml")


@pytest.fixture(scope="module")
def anisotropic():
    return load_model(MODELS / "paper_feedback.yaml", ANISOTROPIC)


@pytest.fixture(scope="module")
def periodic_aniso(anisotropic):
    return sampled.design_periodic_lqg(anisotropic, OMEGA, FS)


@pytest.fixture(scope="module")
def lti_aniso(anisotropic):
    return sampled.best_lti_lqg(anisotropic, OMEGA, FS)


def scaled(mat, omega=OMEGA):
    """Lab matrices in Omega-scaled velocity units (x, v / Omega), so all entries are O(1)."""
    d = np.array([1.0] * 3 + [omega] * 3)
    return mat / d[:, None] * d[None, :]


def rel(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


# ------------------------------------------------------------------------------------------------
# discretization
# ------------------------------------------------------------------------------------------------


def _reference_sample(model, omega, fs, theta_k, n_sub=400):
    """Fine RK4 integration over one sample of the lab ODE with A_lab(theta(t)) from the symbolic lab
    Jacobian: transition Phi, ZOH input Gamma and the noise covariance from the Lyapunov ODE
    dW/dt = A W + W A' + B S_F B' (all in units x, v / Omega)."""
    h = 1.0 / fs
    dt = h / n_sub
    d = np.array([1.0] * 3 + [omega] * 3)
    eq = model.equilibrium_state
    thetas = theta_k + omega * dt * np.arange(2 * n_sub + 1) / 2
    jac = [model.symbolic.lab_jacobians(eq, th) for th in thetas]
    a_s = [np.asarray(a) / d[:, None] * d[None, :] for a, _ in jac]
    b_s = np.asarray(jac[0][1]) / d[:, None]
    noise = b_s @ np.diag(model.force_psd_two_sided) @ b_s.T

    def rhs(i, y):
        a = a_s[i]
        phi, gam, w = y[:, :6], y[:, 6:9], y[:, 9:]
        return np.hstack([a @ phi, a @ gam + b_s, a @ w + w @ a.T + noise])

    y = np.hstack([np.eye(6), np.zeros((6, 3)), np.zeros((6, 6))])
    for j in range(n_sub):
        k1 = rhs(2 * j, y)
        k2 = rhs(2 * j + 1, y + 0.5 * dt * k1)
        k3 = rhs(2 * j + 1, y + 0.5 * dt * k2)
        k4 = rhs(2 * j + 2, y + dt * k3)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y[:, :6], y[:, 6:9], y[:, 9:]


def test_lab_jacobian_is_the_rotated_rotating_frame_matrix(feedback):
    # A_lab(theta) = T A' T^-1 + dT/dt T^-1 with A' from the rotating-frame model
    a_rot, _ = feedback.rotating_frame_matrices(OMEGA)
    for theta in (0.0, 0.4, 2.3):
        t = frame_transform(theta, OMEGA)
        t_dot = (frame_transform(theta + 1e-5, OMEGA) - frame_transform(theta - 1e-5, OMEGA)) / 2e-5
        pred = t @ a_rot @ np.linalg.inv(t) + OMEGA * t_dot @ np.linalg.inv(t)
        a_lab = np.asarray(feedback.symbolic.lab_jacobians(feedback.equilibrium_state, theta)[0])
        assert rel(scaled(pred), scaled(a_lab)) < 1e-8  # central difference of T: ~1e-10
    plant = discretize_lab_plant(feedback, OMEGA, FS)
    assert plant.rigidity_defect < 1e-12
    assert rel(scaled(plant.A_rot), scaled(a_rot)) < 1e-12


@pytest.mark.parametrize(("theta0", "k"), [(0.0, 0), (0.37, 5)])
def test_discretisation_matches_fine_integration_of_the_lab_ode(feedback, theta0, k):
    plant = discretize_lab_plant(feedback, OMEGA, FS, theta0_rad=theta0)
    assert plant.n_samples == N and plant.periodic_samples == N
    theta_k = theta0 + OMEGA * k / FS
    assert plant.thetas_rad[k] == pytest.approx(theta_k, abs=1e-15)
    phi, gam, w = _reference_sample(feedback, OMEGA, FS, theta_k)
    d = np.array([1.0] * 3 + [OMEGA] * 3)
    assert rel(scaled(plant.A_d[k]), phi) < 1e-13  # found 9e-16
    assert rel(plant.B_d[k] / d[:, None], gam) < 1e-13  # found 6e-16
    assert rel(plant.W_d[k] / np.outer(d, d), w) < 1e-12  # found 3e-15 (RK4 self-consistency 4e-14)
    # half-turn periodicity: A_lab(theta + pi) = A_lab(theta)
    two = discretize_lab_plant(feedback, OMEGA, FS, n_samples=2 * N, theta0_rad=theta0)
    for mats in (two.A_d, two.B_d, two.W_d):
        assert rel(mats[N:], mats[:N]) < 1e-12
    # the measurement noise is the simulator's: Var = S_imp / dt_sample
    assert np.allclose(np.diag(plant.V_d), plant.imprecision_psd_m2_s * FS, rtol=1e-15)


def test_noise_covariance_against_gauss_legendre_quadrature(feedback):
    # independent check of the 45 x 45 Van Loan exponential with the rotating noise (recoil makes
    # S_F anisotropic in the lab): W_d = int_0^h Phi(h, s) B S_F B' Phi(h, s)' ds with the exact
    # lab transition Phi(h, s) = T(theta_{k+1}) e^{A'(h - s)} T(theta(s))^-1 (40 nodes)
    assert abs(feedback.force_psd_two_sided[0] / feedback.force_psd_two_sided[1] - 1) > 1e-3
    plant = discretize_lab_plant(feedback, OMEGA, FS, n_samples=3, theta0_rad=0.2, k0=7)
    h = 1.0 / FS
    a_rot = plant.A_rot
    nodes, weights = np.polynomial.legendre.leggauss(40)
    b_lab = np.vstack([np.zeros((3, 3)), np.eye(3) / feedback.mass_kg])
    s_f = np.diag(feedback.force_psd_two_sided)
    for j in range(3):
        theta_k = plant.thetas_rad[j]
        t1 = frame_transform(theta_k + OMEGA * h, OMEGA)
        acc = np.zeros((6, 6))
        for x, wt in zip(nodes, weights, strict=True):
            s = 0.5 * h * (x + 1)
            trans = t1 @ linalg.expm(a_rot * (h - s)) @ np.linalg.inv(
                frame_transform(theta_k + OMEGA * s, OMEGA))
            g = trans @ b_lab
            acc += 0.5 * h * wt * g @ s_f @ g.T
        d = np.array([1.0] * 3 + [OMEGA] * 3)
        assert rel(plant.W_d[j] / np.outer(d, d), acc / np.outer(d, d)) < 1e-13  # found 4e-16
        assert np.all(np.linalg.eigvalsh(plant.W_d[j] / np.outer(d, d)) > 0)


# ------------------------------------------------------------------------------------------------
# designs
# ------------------------------------------------------------------------------------------------


def test_periodic_design_reduces_to_the_lti_discrete_design_for_isotropic_detection():
    # with S_imp,x = S_imp,y and isotropic force noise (recoil off) the rotating-frame sampled
    # problem is time invariant: the periodic DAREs must give the scipy solve_discrete_are design
    # transformed to the lab, K_k = R_k K' T_k^-1, M_k = T_k M' R_k^T
    iso = load_model(MODELS / "paper_feedback.yaml", ISOTROPIC)
    s = discretize_lab_plant(iso, OMEGA, FS).imprecision_psd_m2_s
    assert s[0] == pytest.approx(s[1], rel=1e-12)
    per = sampled.design_periodic_lqg(iso, OMEGA, FS)
    lti = sampled.design_sampled_lti_lqg(iso, OMEGA, FS)
    d = np.array([1.0] * 3 + [OMEGA] * 3)
    for k in range(N):
        assert rel(per.K[k] * d, lti.K[k] * d) < 1e-9
        assert rel(per.M[k] / d[:, None], lti.M[k] / d[:, None]) < 1e-9
        assert rel(per.P[k] / np.outer(d, d), lti.P[k] / np.outer(d, d)) < 1e-9
    assert rel(per.covariance, lti.covariance) < 1e-8
    # the control part is noise independent: equal also with the anisotropic default setup
    feedback = load_model(MODELS / "paper_feedback.yaml")
    per_f = sampled.design_periodic_lqg(feedback, OMEGA, FS)
    lti_f = sampled.design_sampled_lti_lqg(feedback, OMEGA, FS)
    assert max(rel(per_f.K[k] * d, lti_f.K[k] * d) for k in range(N)) < 1e-9
    # ... while the filters differ (S_imp,x = 2 S_imp,y there)
    assert max(rel(per_f.M[k] / d[:, None], lti_f.M[k] / d[:, None]) for k in range(N)) > 1e-2


def test_periodic_design_multipliers_and_rates(periodic_aniso):
    des = periodic_aniso
    assert des.n_gains == N and des.K.shape == (N, 3, 6) and des.M.shape == (N, 6, 3)
    assert des.info["control_residual"] < 1e-10 and des.info["filter_residual"] < 1e-10
    mu = np.abs(des.closed_loop_multipliers)
    assert np.all(mu < 1.0)
    # separation: the 12-dim closed-loop monodromy has the control and the filter multipliers
    both = np.sort(np.abs(np.concatenate([des.control_multipliers, des.filter_multipliers])))
    assert np.allclose(np.sort(mu), both, rtol=1e-7, atol=1e-12)
    # rates per half-turn pi/Omega: control >= 1e5 /s, estimation-limited slowest 1e4..1e5 /s
    half_turn = math.pi / OMEGA
    rate_ctrl = -math.log(np.max(np.abs(des.control_multipliers))) / half_turn
    rate_filt = -math.log(np.max(np.abs(des.filter_multipliers))) / half_turn
    assert rate_ctrl > 1e5
    assert 1e4 < rate_filt < 1e5
    assert des.info["covariance_wrap_residual"] < 1e-10
    # the predicted covariance solves the periodic Lyapunov recursion (checked by one more period)
    again = closed_loop.closed_loop_covariance(des.plant, des.K, des.M, periodic=False,
                                               initial=des.covariance[0]).covariance
    assert rel(again, des.covariance) < 1e-9


def test_incommensurate_rate_is_refused_with_compatible_rates(feedback):
    with pytest.raises(ConfigError, match=r"not an integer.*MHz.*design_finite_horizon_lqg"):
        sampled.design_periodic_lqg(feedback, OMEGA, 10.3e6)
    rates = sampled.commensurate_sample_rates(OMEGA, 10.3e6)
    # pi fs / Omega = 12.36: the nearest are N = 12 (10 MHz) and N = 13
    assert rates == pytest.approx([FS, 13 * OMEGA / math.pi], rel=1e-12)
    for fs in rates:
        n = math.pi * fs / OMEGA
        assert abs(n - round(n)) < 1e-9 * n


def test_finite_horizon_reproduces_the_periodic_design_at_a_commensurate_rate(feedback):
    per = sampled.design_periodic_lqg(feedback, OMEGA, FS)
    fin = sampled.design_finite_horizon_lqg(feedback, OMEGA, FS, 3 * N)
    assert fin.info["control_residual"] < 1e-12 and fin.info["filter_residual"] < 1e-12
    assert fin.info["covariance_residual"] < 1e-5  # bound for a start at -n_head/2
    d = np.array([1.0] * 3 + [OMEGA] * 3)
    for k in range(3 * N):
        assert rel(fin.K[k] * d, per.K[k % N] * d) < 1e-9
        assert rel(fin.M[k] / d[:, None], per.M[k % N] / d[:, None]) < 1e-9
    assert rel(fin.covariance, np.concatenate([per.covariance] * 3)) < 1e-8


def test_finite_horizon_at_an_incommensurate_rate(feedback):
    # pi fs / Omega = 12.37 samples: no periodic design; the long-horizon gains converge
    # (stated residual) and its energy lies between the periodic designs at the same Omega with
    # the two bracketing commensurate sample rates (12 and 13 samples per half-turn), within 0.2 %
    # (found: 1.4e-4 above both, which differ by 4e-5: the 200 samples cover 16.2 half-turns, so
    # the average over the phase-dependent energy, which varies by ~3 %, is incomplete)
    omega = math.pi * FS / 12.37
    with pytest.raises(ConfigError):
        sampled.design_periodic_lqg(feedback, omega, FS)
    n_steps = 200
    fin = sampled.design_finite_horizon_lqg(feedback, omega, FS, n_steps)
    assert fin.info["control_residual"] < 1e-12 and fin.info["filter_residual"] < 1e-12
    assert fin.plant.periodic_samples is None and fin.n_gains == n_steps
    e_fin = fin.energy(feedback)["total_energy_J"]
    e_bracket = [sampled.design_periodic_lqg(feedback, omega, n * omega / math.pi)
                 .energy(feedback)["total_energy_J"] for n in (12, 13)]
    assert min(e_bracket) * (1 - 2e-3) < e_fin < max(e_bracket) * (1 + 2e-3), (e_fin, e_bracket)
    ctrl = PeriodicLqgController(fin, 2)
    ctrl.reset()
    for k in range(n_steps):
        ctrl.step(k / FS, np.zeros((2, 3)) + fin.plant.equilibrium_m)
    with pytest.raises(SolverError, match="increase n_steps"):
        ctrl.step(n_steps / FS, np.zeros((2, 3)))


def test_anisotropic_periodic_beats_best_lti_predicted(anisotropic, periodic_aniso, lti_aniso):
    ep = periodic_aniso.energy(anisotropic)
    el = lti_aniso.energy(anisotropic)
    # best LTI: the optimum over the assumed isotropic noise is near the rotation average
    search = lti_aniso.info["v_search"]
    assert search["energy_best_J"] <= search["energy_averaged_J"] * (1 + 1e-9)
    assert search["energy_best_J"] <= search["energy_harmonic_J"] * (1 + 1e-9)
    # transverse energies: the periodic design is >= 12 % lower (z is decoupled and identical)
    assert np.all(ep["energy_J"][:2] < 0.88 * el["energy_J"][:2]), (ep["energy_J"], el["energy_J"])
    assert ep["energy_J"][2] == pytest.approx(el["energy_J"][2], rel=1e-8)
    assert ep["total_energy_J"] < 0.9 * el["total_energy_J"]
    # and so the LQG cost: it is the optimal periodic (hence also over all LTI) controller
    cost_p = sum(np.trace(periodic_aniso.Q[k] @ periodic_aniso.state_covariance[k]) for k in range(N))
    cost_l = sum(np.trace(lti_aniso.Q[k] @ lti_aniso.state_covariance[k]) for k in range(N))
    assert cost_p < cost_l


@pytest.mark.parametrize("delay", [0, 1])
def test_controller_equations_match_the_closed_loop_maps(anisotropic, delay):
    # noise-free loop (controller class + sampled plant, command applied `delay` samples later)
    # against the closed-loop maps z+ = F_k z of [x; e] behind the predicted covariance; a design
    # run with the wrong delay convention must not match
    des = sampled.design_periodic_lqg(anisotropic, OMEGA, FS, delay_samples=delay)
    plant = des.plant
    rng = np.random.default_rng(1)
    d = np.array([1e-10] * 3 + [1e-10 * OMEGA] * 3)
    x0, e0 = rng.standard_normal(6) * d, rng.standard_normal(6) * d

    def loop(design, loop_delay, n_s=3 * N):
        ctrl = PeriodicLqgController(design, 1, initial_estimate=(x0 - e0)[None])
        ctrl.reset()
        pending = [np.zeros((1, 3))] * loop_delay
        if loop_delay:
            pending = [-(x0 - e0)[None] @ design.K[0].T]
            ctrl.u_applied = pending[0].copy()
        x, xs = x0[None].copy(), []
        for k in range(n_s):
            xs.append(x[0])
            pending.append(ctrl.step(k / FS, x[:, :3] + plant.equilibrium_m))
            x = x @ plant.A_d[k % N].T + pending.pop(0) @ plant.B_d[k % N].T
        return np.array(xs)

    f = closed_loop.closed_loop_maps(plant, des.K, des.M, delay_samples=delay).transition
    z, ref = np.concatenate([x0, e0]), []
    for k in range(3 * N):
        ref.append(z[:6])
        z = f[k % N] @ z
    ref = np.array(ref)
    assert rel(loop(des, delay) / d, ref / d) < 1e-12
    assert rel(loop(des, 1 - delay) / d, ref / d) > 1e-4


@pytest.mark.parametrize("delay", [0, 1])
def test_controller_and_predicted_covariance_on_the_exact_discrete_plant(anisotropic, delay):
    """Monte Carlo of the sampled plant itself (x+ = A_d x + B_d u + w, y = C x + v, exact Gaussian
    w, v; no integrator error) with the controller class, a command returned at sample k applied
    from k + delay (the simulator's convention). 4000 particles from the predicted stationary
    state, 240 samples: the variance of each lab coordinate averaged over samples agrees with the
    prediction within 4 sigma (sigma from the per-particle time averages)."""
    des = sampled.design_periodic_lqg(anisotropic, OMEGA, FS, delay_samples=delay)
    plant = des.plant
    n_p, n_s = 4000, 240
    rng = np.random.default_rng(3)
    x, xhat0 = des.stationary_initial_states(rng, n_p)
    x = x - np.concatenate([plant.equilibrium_m, np.zeros(3)])
    ctrl = PeriodicLqgController(des, n_p, initial_estimate=xhat0)
    ctrl.reset()
    pending = [np.zeros((n_p, 3))] * delay
    if delay:  # stationary start: the command in flight is the one the loop would have computed
        pending = [-xhat0 @ des.K[0].T]
        ctrl.u_applied = pending[0].copy()
    w_root = [np.linalg.cholesky(w + 1e-30 * np.eye(6) * np.trace(w)) for w in plant.W_d]
    v_std = np.sqrt(np.diag(plant.V_d))
    acc = np.zeros((n_p, 6))
    for k in range(n_s):
        i = k % N
        acc += x**2
        y = x[:, :3] + rng.standard_normal((n_p, 3)) * v_std + plant.equilibrium_m
        pending.append(ctrl.step(k / FS, y))
        u = pending.pop(0)
        x = x @ plant.A_d[i].T + u @ plant.B_d[i].T + rng.standard_normal((n_p, 6)) @ w_root[i].T
    per_particle = acc / n_s
    pred = np.diagonal(des.state_covariance, axis1=1, axis2=2).mean(axis=0)
    z = (per_particle.mean(axis=0) - pred) / (per_particle.std(axis=0, ddof=1) / math.sqrt(n_p))
    assert np.all(np.abs(z) < 4), z
    if delay:  # one sample of delay costs energy (0.4 % here: fs >> the closed-loop rates)
        e0 = sampled.design_periodic_lqg(anisotropic, OMEGA, FS).energy(anisotropic)
        assert des.energy(anisotropic)["total_energy_J"] > 1.001 * e0["total_energy_J"]


# ------------------------------------------------------------------------------------------------
# on the simulator (linear plant; the kernel is shared by every run of this file)
# ------------------------------------------------------------------------------------------------


def _run(model, design, n_particles, duration_s, seed, stationary=True):
    rng = np.random.default_rng(seed)
    if stationary:
        states, estimates = design.stationary_initial_states(rng, n_particles)
    else:
        states, estimates = None, None
    ctrl = PeriodicLqgController(design, n_particles, initial_estimate=estimates)
    ds = simulate(model, omega=OMEGA, duration_s=duration_s, dt_s=DT, n_particles=n_particles,
                  seed=seed, plant="linear", controller=ctrl, sample_rate_hz=FS,
                  initial=states, save_every=round(1 / (FS * DT)))
    x = np.concatenate([ds["position"].values - design.plant.equilibrium_m,
                        ds["velocity"].values], axis=-1)  # (sample, particle, 6)
    return ds, x


def _energies(model, design, x):
    """(sample, particle, 3) rotating-frame energies per axis [J] of lab states x at samples 0, 1, ..."""
    t_inv = np.linalg.inv(design.plant.frames(np.arange(x.shape[0])))
    rot = np.einsum("tij,tpj->tpi", t_inv, x)
    q = np.diag(energy_weights(model, OMEGA))
    return rot[..., :3] ** 2 * q[:3] + rot[..., 3:] ** 2 * q[3:]


def test_periodic_controller_cools_from_the_thermal_state(anisotropic, periodic_aniso):
    """Thermal (293 K) initial states of the Gaussian tweezer, estimate 0 (so e_0 = x_0); 32
    particles x 150 us. The predicted transient is the closed-loop covariance propagated from that
    initial covariance; the simulated energy, averaged over 10-us windows, agrees with it within
    4 sigma (sigma: std over particles / sqrt(32)) at 6 times, and drops by > 1e3."""
    des, n_p, n_s = periodic_aniso, 32, 1500
    ds, x = _run(anisotropic, des, n_p, n_s / FS, seed=4, stationary=False)
    assert bool(ds["survived"].all())
    e_sim = _energies(anisotropic, des, x).sum(axis=2)  # (sample, particle)
    kt_m = sc.k * anisotropic.temperature_K / anisotropic.mass_kg
    var = np.concatenate([kt_m / anisotropic.gaussian_tweezer_frequencies_rad_s ** 2, [kt_m] * 3])
    cov0 = np.kron(np.ones((2, 2)), np.diag(var))
    long = discretize_lab_plant(anisotropic, OMEGA, FS, n_samples=n_s + 1)
    reps = (n_s + 1) // N + 1
    cov = closed_loop.closed_loop_covariance(long, np.tile(des.K, (reps, 1, 1))[: n_s + 1],
                                             np.tile(des.M, (reps, 1, 1))[: n_s + 1],
                                             periodic=False, initial=cov0).covariance
    e_pred = closed_loop.closed_loop_energy(anisotropic, long, cov[:, :6, :6])[
        "energy_per_sample_J"].sum(axis=1)
    assert e_pred[0] / sc.k > 100  # K: hot start
    for t_end in range(250, n_s + 1, 250):
        window = slice(t_end - 100, t_end)
        sim = e_sim[window].mean(axis=0)
        z = (sim.mean() - e_pred[window].mean()) / (sim.std(ddof=1) / math.sqrt(n_p))
        assert abs(z) < 4, (t_end, z, sim.mean() / e_pred[window].mean())
    assert e_sim[-100:].mean() < 1e-2 * e_sim[0].mean()  # predicted: 1.5e-3
    # it keeps cooling towards the stationary value (300 us more would reach it within 10 %)
    assert e_pred[-1] < 1e3 * des.energy(anisotropic)["total_energy_J"]


def test_simulated_covariance_and_anisotropic_comparison(anisotropic, periodic_aniso, lti_aniso):
    """Stationary start (x_0, xhat_0 drawn from the predicted covariance at sample 0), 128
    particles x 200 us (2000 samples), same seed for both designs (common random numbers).

    sigma of each quantity: std over particles of the per-particle time average / sqrt(n)
    (particles are independent). Tolerances: |sim - pred| < 4 sigma for each of the 9 quantities
    (6 lab variances averaged over the half-turn, 3 rotating-frame energies) of each design, and
    the paired difference of the transverse energy (LTI - periodic; predicted 17 % of the LTI
    energy) > 5 sigma and within 4 sigma of the predicted difference.
    """
    n_p, seed = 192, 21
    results = {}
    for name, des in (("periodic", periodic_aniso), ("lti", lti_aniso)):
        ds, x = _run(anisotropic, des, n_p, 200e-6, seed)
        assert bool(ds["survived"].all())
        x = x[:-1]
        n_t = x.shape[0]
        phase = np.arange(n_t) % N
        # lab variances (particle, 6), time-averaged; predicted: the covariance at the same phases
        var_sim = (x**2).mean(axis=0)
        var_pred = np.diagonal(des.state_covariance, axis1=1, axis2=2)[phase].mean(axis=0)
        z_var = (var_sim.mean(axis=0) - var_pred) / (var_sim.std(axis=0, ddof=1) / math.sqrt(n_p))
        assert np.all(np.abs(z_var) < 4), (name, z_var)
        e_sim = _energies(anisotropic, des, x).mean(axis=0)  # (particle, 3)
        e_pred = des.energy(anisotropic)["energy_per_sample_J"][phase].mean(axis=0)
        z_e = (e_sim.mean(axis=0) - e_pred) / (e_sim.std(axis=0, ddof=1) / math.sqrt(n_p))
        assert np.all(np.abs(z_e) < 4), (name, z_e)
        results[name] = (e_sim[:, :2].sum(axis=1), e_pred[:2].sum())
    diff = results["lti"][0] - results["periodic"][0]
    sigma = diff.std(ddof=1) / math.sqrt(n_p)
    pred_diff = results["lti"][1] - results["periodic"][1]
    assert diff.mean() > 5 * sigma
    assert results["lti"][0].mean() > 1.1 * results["periodic"][0].mean()  # predicted ratio 1.20
    assert abs(diff.mean() - pred_diff) < 4 * sigma, (diff.mean(), pred_diff, sigma)


def test_exact_linear_paths_have_the_exact_covariance_and_match_the_simulator():
    """Table I at 1.5 Omega_c, 10 mbar, from the thermal tweezer state: 4000 exact paths at 2 MHz
    (one Van Loan step per 0.5 us) reproduce the exact covariance recursion P' = A P A' + W (4
    sigma, sigma = sqrt(2/n) per variance), and the SRA simulator's linear plant at 2 ns gives the
    same variances at 20 us (4 sigma of the difference)."""
    from saddlectl.control.exact_sampling import exact_linear_paths
    from saddlectl.linear.gaussian import LinearGaussianModel
    from saddlectl.linear.sampled import sampled_lab_plant
    from saddlectl.protocols.protocol import Protocol
    from saddlectl.simulator.core import simulate
    from saddlectl.simulator.plant import thermal_initial_states

    model = load_model(MODELS / "paper_table1.yaml")
    lgm = LinearGaussianModel(model)
    omega = 1.5 * model.omega_c_closed_form()
    protocol = Protocol(np.array([0.0, 1e-3]), np.array([omega, omega]), omega_max_rad_s=2 * omega,
                        slew_limit_rad_s2=1e12)
    fs, n_samples, n = 2e6, 40, 4000
    initial = thermal_initial_states(model, np.random.default_rng(1), n)
    times, paths = exact_linear_paths(lgm, protocol, fs, n_samples, initial, seed=2)
    assert times[-1] == pytest.approx(20e-6)
    plant = sampled_lab_plant(lgm, protocol.drive, fs, n_samples, measurement_psd=np.ones(3))
    p = np.cov((initial - lgm.equilibrium).T)
    for k in range(n_samples):
        p = plant.A_d[k] @ p @ plant.A_d[k].T + plant.W_d[k]
    exact_var = np.diag(p)
    sampled_var = (paths[-1] - lgm.equilibrium).var(axis=0)
    assert np.all(np.abs(sampled_var / exact_var - 1) < 4 * np.sqrt(2 / n))
    ds = simulate(model, omega=omega, duration_s=20e-6, dt_s=2e-9, n_particles=n, seed=3,
                  plant="linear", initial=initial, save_every=10000)
    simulated_var = (ds["position"].values[-1] - lgm.equilibrium[:3]).var(axis=0)
    assert np.all(np.abs(simulated_var / sampled_var[:3] - 1) < 4 * np.sqrt(4 / n))
