"""The simulator's plant of the vectorial field: the force surrogate, its kernels and the Monte Carlo check.

The surrogate (saddlectl.simulator.force_surrogate) claims to be exact in theta (harmonics 0, 2, 4
from 8 angles) and states its error in its region; the stepper evaluates it with hand-written loops
(saddlectl.simulator.surrogate_kernels) that must equal the SX definition of the plant to rounding;
and the nonlinear plant must reproduce the periodic linear theory where it holds (stationary
spreads) and the exact Floquet threshold of linear polarisation, which the average-shape formula
misses by 15 % for the unclipped paper beam.
"""

import math

import casadi as ca
import numpy as np
import pytest
from testkit import MODELS

from saddlectl import load_model
from saddlectl.errors import ConfigError
from saddlectl.simulator import kernels
from saddlectl.simulator.core import simulate
from saddlectl.simulator.force_surrogate import fit_force_surrogate, linear_force_surrogate
from saddlectl.simulator.plant import plant_function
from saddlectl.stability.noise_response import periodic_stationary_covariance

VECTORIAL = {"beam.focusing.model": "vectorial", "forces.scattering": False}
UNCLIPPED = {**VECTORIAL, "beam.focusing.filling_factor": 1.0, "beam.focusing.aperture": False}


@pytest.fixture(scope="module")
def unclipped_x():
    return load_model(MODELS / "paper_table1.yaml", UNCLIPPED)


@pytest.fixture(scope="module")
def unclipped_circular():
    return load_model(MODELS / "paper_table1.yaml", {**UNCLIPPED, "laser.polarization": "circular"})


def _exact(model, points, thetas):
    points, thetas = np.atleast_2d(points), np.atleast_1d(thetas)
    mapped = model.symbolic.optical_force.map(points.shape[0])
    return np.asarray(mapped(points.T, thetas[None, :])).T


def test_the_force_is_exactly_harmonics_0_2_4_of_theta():
    """With scattering (a force at the centre that varies with theta) the first-order surrogate,
    built from 8 angles, equals the exact force and Jacobian at any angle."""
    model = load_model(MODELS / "paper_table1.yaml", {
        "beam.focusing.model": "vectorial", "beam.focusing.filling_factor": 1.0,
        "beam.focusing.aperture": False, "laser.power": 1.0})
    linear = linear_force_surrogate(model)
    center = model.equilibrium_state[:3]
    thetas = np.random.default_rng(5).uniform(0, 2 * np.pi, 7)
    exact = _exact(model, np.repeat(center[None], 7, axis=0), thetas)
    assert np.abs(exact[:, 2]).max() > 1e-3 * linear.force_scale_N  # the 2 Omega axial drive exists
    np.testing.assert_allclose(linear.force(np.repeat(center[None], 7, axis=0), thetas), exact,
                               rtol=0, atol=1e-12 * linear.force_scale_N)
    r = ca.SX.sym("r", 3)
    th = ca.SX.sym("th")
    jac = ca.Function("j", [r, th], [ca.jacobian(model.symbolic.optical_force(r, th), r)])
    step = 1e-3 * linear.semi_axes_m
    for t in thetas[:3]:
        columns = [(linear.force(center + step[i] * np.eye(3)[i], t)
                    - linear.force(center - step[i] * np.eye(3)[i], t)) / (2 * step[i]) for i in range(3)]
        np.testing.assert_allclose(np.column_stack(columns), np.asarray(jac(center, t)), rtol=1e-10,
                                   atol=1e-12 * np.abs(np.asarray(jac(center, t))).max())


@pytest.mark.parametrize("overrides", [UNCLIPPED, {**VECTORIAL, "beam.focusing.filling_factor": 0.6}],
                         ids=["unclipped_f0_1", "na06_f0_06"])
def test_stated_error_holds_on_fresh_points(overrides):
    """Degree 8 in the default region: stated error below 1e-5 of the largest force; 300 new
    points at new angles stay within twice the stated maximum."""
    model = load_model(MODELS / "paper_table1.yaml", overrides)
    surrogate = fit_force_surrogate(model)
    assert surrogate.degree == 8 and surrogate.max_error < 1e-5
    assert surrogate.rms_error < surrogate.max_error
    rng = np.random.default_rng(11)
    v = rng.normal(size=(300, 3))
    v *= (rng.uniform(size=(300, 1)) ** (1 / 3)) / np.linalg.norm(v, axis=1)[:, None]
    points = surrogate.center_m + v * surrogate.semi_axes_m
    thetas = rng.uniform(0, 2 * np.pi, 300)
    error = np.linalg.norm(surrogate.force(points, thetas) - _exact(model, points, thetas), axis=1)
    assert error.max() <= 2 * surrogate.max_error * surrogate.force_scale_N
    # the region is half the trap's own scales: the x' peak distance and the distance of the
    # largest axial restoring force (16 angles, 1 nm grid, independently of the 8-angle average)
    x_peak = model.peak_positions()[0]
    thetas16 = np.pi * np.arange(16) / 16

    def fz(z):
        return np.mean([_exact(model, np.column_stack([0 * z, 0 * z, z]), np.full(z.size, t))[:, 2]
                        for t in thetas16], axis=0)

    coarse = model.z_eq_m + np.arange(1, 3 * model.beam.rayleigh_range_m / 1e-8) * 1e-8
    best = coarse[np.argmin(fz(coarse))]
    fine = best + np.arange(-10, 11) * 1e-9
    z_range = fine[np.argmin(fz(fine))] - model.z_eq_m
    np.testing.assert_allclose(surrogate.semi_axes_m[:2], 0.5 * x_peak, rtol=1e-12)
    assert surrogate.semi_axes_m[2] == pytest.approx(0.5 * z_range, abs=1e-9)


@pytest.mark.parametrize("per_particle", [False, True], ids=["shared", "per_particle"])
@pytest.mark.parametrize("plant", ["full", "linear"])
def test_loop_kernels_equal_the_sx_plant(unclipped_x, plant, per_particle):
    """The stepper's loop code and the SX definition of the plant agree to rounding, with a power
    scale, an ellipticity and beam offsets."""
    func = plant_function(unclipped_x, plant, ellipticity=0.05)
    module = kernels.stepper(func, kernels.SRA3, per_particle=per_particle).module
    rng = np.random.default_rng(3)
    lanes = 5
    st = unclipped_x.equilibrium_state[:, None] + rng.normal(size=(6, lanes)) * np.array(
        [1e-7, 1e-7, 2e-7, 1e-3, 1e-3, 1e-3])[:, None]
    f = rng.normal(size=(3, lanes)) * 1e-16
    u = np.vstack([rng.uniform(0, 6, lanes), 1 + 0.1 * rng.normal(size=lanes),
                   rng.normal(size=(2, lanes)) * 2e-8])
    hp = np.empty(module._N0)
    module.stage0(func.parameters, hp)
    k = np.empty((6, lanes))
    if per_particle:
        module._particle_part(st, u, f, hp, k)
        expected = np.column_stack([np.asarray(func(st[:, l], u[:, l], f[:, l])).ravel()
                                    for l in range(lanes)])
        np.testing.assert_allclose(k, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
        return
    for l in range(lanes):  # the shared variant: one set of time inputs per call
        drives = np.tile(u[:, l], (1, 3, 1))
        ht = np.empty((1, 3, module._N1))
        module.stage1(0, 1, drives, hp, ht)
        module._particle_part(st, f, hp, ht[0, 0], k)
        expected = np.column_stack([np.asarray(func(st[:, j], u[:, l], f[:, j])).ravel()
                                    for j in range(lanes)])
        np.testing.assert_allclose(k, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


def test_a_particle_outside_the_region_escapes_at_once(unclipped_x):
    surrogate = fit_force_surrogate(unclipped_x)
    initial = np.tile(unclipped_x.equilibrium_state, (2, 1))
    initial[1, 2] += 1.01 * surrogate.semi_axes_m[2]
    ds = simulate(unclipped_x, omega=1.5 * unclipped_x.omega_c_closed_form(), duration_s=1e-8,
                  dt_s=1e-9, n_particles=2, seed=0, initial=initial)
    assert ds.survived.values.tolist() == [True, False]
    assert ds.attrs["force_model"].startswith("vectorial field: polynomial of degree 8")
    np.testing.assert_allclose(ds.attrs["escape_semi_axes_m"], surrogate.semi_axes_m)


def test_a_surrogate_for_the_paraxial_model_is_refused(unclipped_x):
    paraxial = load_model(MODELS / "paper_table1.yaml")
    with pytest.raises(ConfigError, match="surrogate: only the vectorial field"):
        simulate(paraxial, omega=1.5 * paraxial.omega_c_closed_form(), duration_s=1e-8, dt_s=1e-9,
                 n_particles=1, seed=0, surrogate=fit_force_surrogate(unclipped_x))


def _stationary(model, omega, *, n, seed, duration_s=3e-4):
    """Simulated lab variances (3,) and their sigmas, predicted variances, survival."""
    mean, start, growth = periodic_stationary_covariance(model, omega)
    assert growth < 0
    rng = np.random.default_rng(seed)
    initial = rng.multivariate_normal(model.equilibrium_state, start, size=n)
    ds = simulate(model, omega=omega, duration_s=duration_s, dt_s=5e-9, n_particles=n, seed=seed,
                  save_every=20, initial=initial)
    d = ds.position.values - model.equilibrium_state[:3]
    per_particle = (d**2).mean(axis=0)  # time average of each particle, (n, 3)
    return (per_particle.mean(axis=0), per_particle.std(axis=0, ddof=1) / math.sqrt(n),
            np.diag(mean)[:3], float(ds.survived.mean()))


def test_stationary_spread_matches_the_periodic_theory_in_linear_polarisation(unclipped_x):
    """Unclipped paper beam, x polarisation, 10 mbar, 1.5 Omega_c (closed form): the lab variances
    of 300 particles over 0.3 ms (started in the predicted state at theta = 0) agree with the
    periodic Lyapunov solution at 4 sigma (sigma from the spread of per-particle time averages).
    The lens makes <x^2> and <y^2> differ by 3x (the shape breathes as it turns); the check sees it."""
    sim, sigma, pred, survival = _stationary(unclipped_x, 1.5 * unclipped_x.omega_c_closed_form(),
                                             n=300, seed=21)
    assert survival == 1.0
    assert pred[0] > 2.5 * pred[1]
    assert np.all(np.abs(sim - pred) < 4 * sigma), (sim / pred, sigma / pred)
    assert np.all(sigma / pred < 0.03)


def test_the_floquet_threshold_of_linear_polarisation_holds_on_the_nonlinear_plant(
        unclipped_x, unclipped_circular):
    """Between the average-shape threshold (193.6 kHz) and the Floquet threshold of x polarisation
    (222.6 kHz): circular traps every particle, x loses every one within 0.1 ms (predicted growth
    5.6e5 /s)."""
    closed = unclipped_x.omega_c_closed_form()
    omega = 1.075 * closed
    assert periodic_stationary_covariance(unclipped_x, omega)[2] > 1e5
    lost = simulate(unclipped_x, omega=omega, duration_s=1e-4, dt_s=5e-9, n_particles=100, seed=4)
    assert float(lost.survived.mean()) == 0.0
    kept = simulate(unclipped_circular, omega=omega, duration_s=1e-4, dt_s=5e-9, n_particles=100,
                    seed=4)
    assert float(kept.survived.mean()) == 1.0
