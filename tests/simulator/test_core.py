import math

import numpy as np
import pytest
from scipy import constants as sc
from testkit import MODELS

from saddlectl import load_model
from saddlectl.drive import Drive
from saddlectl.errors import ConfigError
from saddlectl.linalg.lyapunov import stationary_covariance
from saddlectl.simulator.core import simulate, to_rotating_frame
from saddlectl.simulator.feedback import ColdDamping
from saddlectl.simulator.plant import plant_function


@pytest.fixture(scope="module")
def gaussian():
    return load_model(MODELS / "paper_table1.yaml", {
        "beam.modes": [{"p": 0, "l": 0, "amplitude": 1.0}], "gas.pressure": "100 mbar",
        "forces.scattering": False})  # equilibrium at the focus, where focal_stiffness applies


def test_equipartition_in_a_harmonic_trap(gaussian):
    # LG00 tweezer, linear plant: <x_i^2> = k_B T / (m omega_i^2). N = 400 particles; with 4 saved
    # times the effective sample is at least N, so the relative standard error of each variance is
    # at most sigma = sqrt(2/N) = 7.1 %; the test allows 3 sigma.
    n = 400
    ds = simulate(gaussian, omega=0.0, duration_s=40e-6, dt_s=4e-9, n_particles=n, seed=11,
                  plant="linear", save_every=2500)
    wx2, wy2, wz2 = gaussian.focal_stiffness()  # saddle convention: wx2 < 0 means trapping
    omega2 = np.array([-wx2, wy2, wz2])
    expected = sc.k * gaussian.temperature_K / (gaussian.mass_kg * omega2)
    pos = ds["position"].values[1:] - gaussian.equilibrium_state[:3]
    measured = np.mean(pos**2, axis=(0, 1))
    sigma = np.sqrt(2 / n)
    assert np.all(np.abs(measured / expected - 1) < 3 * sigma), measured / expected
    kinetic = np.mean(ds["velocity"].values[1:] ** 2, axis=(0, 1))
    assert np.all(np.abs(kinetic * gaussian.mass_kg / (sc.k * gaussian.temperature_K) - 1)
                  < 3 * sigma)


def test_linear_plant_stationary_covariance_matches_lyapunov(table1):
    # Omega = 1.5 Omega_c, 10 mbar: rotating-frame stationary covariance from A P + P A' + Q = 0.
    # 300 particles, 6 saved times in the last 50 us (>= 1/gamma apart at most partly correlated):
    # sigma = sqrt(2/300) = 8.2 % per variance (conservative, N_eff = 300); allowed 3.5 sigma.
    omega = 1.5 * table1.omega_c_closed_form()
    n = 300
    ds = simulate(table1, omega=omega, duration_s=200e-6, dt_s=4e-9, n_particles=n, seed=5,
                  plant="linear", save_every=2500)
    assert bool(ds["survived"].all())
    a, b = table1.rotating_frame_matrices(omega)
    q = b @ np.diag(table1.force_psd_two_sided) @ b.T
    p = stationary_covariance(a, q)
    rot = to_rotating_frame(ds).sel(time=slice(150e-6, None))
    pos = rot["position"].values - table1.equilibrium_state[:3]
    measured = np.mean(pos**2, axis=(0, 1))
    ratio = measured / np.diag(p)[:3]
    assert np.all(np.abs(ratio - 1) < 3.5 * np.sqrt(2 / n)), ratio


def test_same_seed_same_trajectories_and_different_seed_differs(table1):
    kwargs = dict(omega=1.2 * table1.omega_c_closed_form(), duration_s=2e-6, dt_s=2e-9,
                  n_particles=4, save_every=100)
    import saddlectl

    a = saddlectl.simulate(table1, seed=3, **kwargs)  # the plain top-level function
    b = simulate(table1, seed=3, **kwargs)
    c = simulate(table1, seed=4, **kwargs)
    np.testing.assert_array_equal(a["position"].values, b["position"].values)
    assert not np.allclose(a["position"].values, c["position"].values)


def test_slow_rotation_ejects_and_flags_escape(table1):
    # Omega = 0.5 Omega_c: the paper's regime (b), the particle is expelled
    ds = simulate(table1, omega=0.5 * table1.omega_c_closed_form(), duration_s=300e-6, dt_s=5e-9,
                  n_particles=8, seed=2, save_every=1000)
    assert not bool(ds["survived"].any())
    assert np.all(ds["escape_time"].values > 0)
    last = ds["position"].isel(time=-1).values
    assert np.isnan(last).all()


def test_cold_damping_removes_energy(table1):
    feedback = load_model(MODELS / "paper_feedback.yaml")
    omega = 1.5 * feedback.omega_c_closed_form()
    kwargs = dict(omega=omega, duration_s=100e-6, dt_s=2e-9, n_particles=40, seed=8,
                  save_every=1000, plant="linear", measurement_noise=False)
    free = simulate(feedback, **kwargs)
    ctrl = ColdDamping(feedback.mass_kg, [2e5, 2e5, 2e5], sample_rate_hz=25e6)
    cooled = simulate(feedback, controller=ctrl, sample_rate_hz=25e6, delay_samples=1, **kwargs)
    energy_free = np.nanmean(free["velocity"].isel(time=-1).values ** 2)
    energy_cooled = np.nanmean(cooled["velocity"].isel(time=-1).values ** 2)
    # cold damping at 2e5 /s for 100 us leaves the stationary share gamma_gas / Gamma_fb of the
    # thermal energy (~1e-7; measured 3.0e-7). Each mean of 120 squared Gaussian velocities has a
    # relative sigma of sqrt(2/120) = 13 %, so 1e-5 is far outside any fluctuation while a
    # controller that only halved the energy (or did nothing) fails
    assert energy_cooled < 1e-5 * energy_free


def test_bad_arguments():
    model = load_model(MODELS / "paper_table1.yaml")
    with pytest.raises(ConfigError, match="plant: got 'quadratic'"):
        simulate(model, omega=1e6, duration_s=1e-6, dt_s=1e-9, n_particles=1, seed=0,
                 plant="quadratic")
    with pytest.raises(ConfigError, match=r"initial: expected shape \(2, 6\)"):
        simulate(model, omega=1e6, duration_s=1e-6, dt_s=1e-9, n_particles=2, seed=0,
                 initial=np.zeros((3, 6)))
    with pytest.raises(ConfigError, match="sample_rate_hz"):
        simulate(model, omega=1e6, duration_s=1e-6, dt_s=1e-9, n_particles=1, seed=0,
                 controller=ColdDamping(1.0, [1, 1, 1], 1e6))


def test_callable_schedule_theta_is_the_integral_far_from_zero():
    from saddlectl.simulator.schedule import OmegaSchedule

    w0, eps, nu = 2.6e6, 0.3, 2 * np.pi * 274e3
    schedule = OmegaSchedule.from_callable(lambda t: w0 * (1 + eps * np.cos(nu * t)))

    def exact(t):
        return w0 * t + w0 * eps * np.sin(nu * t) / nu

    # a chunk of stage times far from t = 0, as the simulator requests them
    times = 0.5e-3 + np.arange(64)[:, None] * 1e-9 + np.array([0.0, 0.5, 1.0])[None, :] * 1e-9
    np.testing.assert_allclose(schedule.theta(times), exact(times), rtol=1e-12)
    pw = OmegaSchedule.piecewise_linear([0.0, 1e-4, 3e-4], [w0, 0.5 * w0, 0.0])
    assert pw.theta(np.array([3e-4]))[0] == pytest.approx(w0 * 0.75e-4 + 0.5 * w0 * 1e-4, rel=1e-13)


def test_a_drive_is_accepted_with_or_without_power_modulation(table1):
    from saddlectl.drive import Drive

    omega = 1.2 * table1.omega_c_closed_form()
    kwargs = dict(duration_s=1e-6, dt_s=2e-9, n_particles=2, seed=3, save_every=100)
    drive = Drive(omega, 0.1, 3e5)
    ds = simulate(table1, omega=drive, **kwargs)
    np.testing.assert_array_equal(ds["theta"].values, drive.theta(ds["time"].values))
    assert ds.attrs["schedule"] == drive.description
    same = simulate(table1, omega=Drive.constant(omega), **kwargs)
    plain = simulate(table1, omega=omega, **kwargs)
    np.testing.assert_array_equal(same["position"].values, plain["position"].values)
    modulated = Drive(omega, power_depth=0.1, power_frequency_hz=1e5)
    ds = simulate(table1, omega=modulated, **kwargs)  # the power factor scales the force
    assert ds.attrs["schedule"] == modulated.description and "power" in modulated.description
    assert not np.array_equal(ds["position"].values, plain["position"].values)


def test_auto_step_is_the_stated_rule_and_divides_the_run(table1):
    from saddlectl.simulator.core import AUTO_STEP_RATE, auto_step

    omega = 1.6 * table1.omega_c_closed_form()
    curvature = math.sqrt(max(abs(w2) for w2 in table1.focal_stiffness()))
    rule = AUTO_STEP_RATE / (omega + curvature)
    step = auto_step(table1, omega, 1e-6)
    assert step <= rule and step > 0.9 * rule and 1e-6 / step == pytest.approx(round(1e-6 / step))
    assert 19e-9 < step < 21e-9  # Table I at 1.6 Omega_c: 20 ns (verified by step_convergence)
    with_controller = auto_step(table1, omega, 1e-6, sample_rate_hz=10e6)
    assert with_controller <= rule and (1 / (10e6 * with_controller)) == pytest.approx(
        round(1 / (10e6 * with_controller)), abs=1e-9)
    ds = simulate(table1, omega=omega, duration_s=1e-6, dt_s="auto", n_particles=2, seed=0)
    assert ds.attrs["dt_s"] == step
    with pytest.raises(ConfigError, match=r'dt_s: got .fast., expected a finite time > 0 s or "auto"'):
        simulate(table1, omega=omega, duration_s=1e-6, dt_s="fast", n_particles=2, seed=0)


@pytest.fixture(scope="module")
def quantum():
    return load_model(MODELS / "quantum_uhv.yaml")  # 1e-9 mbar: the recoil is 200-1400 x the gas


def test_light_off_leaves_free_flight_with_gas_noise_only(quantum):
    """Light off from t = 0 (saddle turning at 1.5 Omega_c), 2000 particles at rest at the
    equilibrium: no force, so v is the gas's Ornstein-Uhlenbeck process, <v^2> = (S_gas / m^2)
    (1 - exp(-2 gamma t)) / (2 gamma) (the stepper adds diffusion dW with diffusion^2 = S / m^2,
    two-sided S), and <(x - x0)^2> = (S_gas / m^2) t^3 / 3 (gamma t = 3e-11). Full plant; sigma of
    a variance sqrt(2 / n) = 3.2 %, allowed 4 sigma (measured within 1.3 sigma). With the recoil the
    variances would be 200 to 1400 times larger."""
    n, duration, dt = 2000, 10e-6, 1e-8
    m, gamma = quantum.mass_kg, quantum.damping_rate_per_s
    rest = np.tile(quantum.equilibrium_state, (n, 1))
    drive = Drive.piecewise_linear([0.0], [1.5 * quantum.omega_c_closed_form()], power_off_s=0.0)
    ds = simulate(quantum, omega=drive, duration_s=duration, dt_s=dt, n_particles=n, seed=4,
                  plant="full", save_every=250, initial=rest)
    assert ds.attrs["light_off_s"] == 0.0 and np.all(ds["power_scale"].values == 0.0)
    t = ds.time.values[1:, None]
    d_gas = quantum.gas_force_psd_two_sided / m**2
    v2 = np.mean(ds["velocity"].values[1:] ** 2, axis=1)
    x2 = np.mean((ds["position"].values[1:] - quantum.equilibrium_state[:3]) ** 2, axis=1)
    sigma = math.sqrt(2 / n)
    assert np.all(np.abs(v2 / (d_gas * -np.expm1(-2 * gamma * t) / (2 * gamma)) - 1) < 4 * sigma)
    assert np.all(np.abs(x2 / (d_gas * t**3 / 3) - 1) < 4 * sigma)
    with_recoil = 1 + quantum.recoil_force_psd_two_sided / quantum.gas_force_psd_two_sided
    assert np.all(with_recoil > 1 + 10 * sigma)  # the test would see the recoil


class _ZeroForce:
    """A controller that never pushes (the run with it splits into controller samples)."""

    def reset(self):
        pass

    def step(self, t_s, y):
        return np.zeros_like(y)


def test_light_off_is_rounded_to_the_step_grid_with_and_without_a_controller(quantum):
    """t_off = 3.4567 us at dt = 10 ns is step 346: the steps before it are lit throughout, the
    steps from it on are dark, in a run split into 7-step controller samples (the light-off falls
    inside one) exactly as in one without a controller."""
    omega = 1.5 * quantum.omega_c_closed_form()
    kwargs = dict(duration_s=6e-6, dt_s=1e-8, n_particles=20, seed=8, plant="full")
    dark = Drive.piecewise_linear([0.0], [omega], power_off_s=3.4567e-6)
    a = simulate(quantum, omega=dark, **kwargs)
    b = simulate(quantum, omega=dark, controller=_ZeroForce(), sample_rate_hz=1 / 7e-8, **kwargs)
    lit = simulate(quantum, omega=dark.with_power_off(None), **kwargs)
    assert a.attrs["light_off_s"] == pytest.approx(3.46e-6, rel=1e-12)
    assert a.attrs["schedule"].endswith("light off at t >= 3.46e-06 s")
    assert math.isnan(lit.attrs["light_off_s"])
    np.testing.assert_array_equal(a["power_scale"].values, np.where(np.arange(601) >= 346, 0.0, 1.0))
    np.testing.assert_array_equal(a["position"].values, b["position"].values)
    np.testing.assert_array_equal(a["velocity"].values, b["velocity"].values)
    # identical to the lit run up to the state at step 346, different from the next step on
    np.testing.assert_array_equal(a["velocity"].values[:347], lit["velocity"].values[:347])
    assert np.all(a["velocity"].values[347:] != lit["velocity"].values[347:])


@pytest.mark.parametrize("plant", ["full", "linear"])
def test_dark_plants_have_no_optical_force(table1, plant):
    """Power scale 0: both plants are free flight, ds/dt = (v, -gamma v) (the linear plant's
    J_s(theta, P) is linear in P, so it keeps no optical stiffness); at power 1 they are not."""
    func = plant_function(table1, plant)
    rng = np.random.default_rng(2)
    gamma = table1.damping_rate_per_s
    for _ in range(4):
        s = table1.equilibrium_state + np.r_[rng.normal(size=3) * 1e-7, rng.normal(size=3) * 1e-2]
        theta = rng.uniform(0, 2 * math.pi)
        free = np.r_[s[3:], -gamma * s[3:]]
        np.testing.assert_array_equal(np.asarray(func(s, [theta, 0.0, 0.0, 0.0], np.zeros(3))).ravel(),
                                      free)
        lit = np.asarray(func(s, [theta, 1.0, 0.0, 0.0], np.zeros(3))).ravel()
        assert np.max(np.abs(lit - free)[3:]) > 1e3  # m/s^2: the optical force, when lit
