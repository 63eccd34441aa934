"""The simulator's plant with the setup imperfections of the analysis and per-particle technical noise.

The optical force of a lab-fixed ellipticity e, a power scale p and a beam offset d is
``p D^-1 F(D^-1 (r - d), theta) / (s_x s_y)`` (:func:`perturbed_optical_force`, shared by the
lab-frame stability analysis and the plant). Here: that formula against the analysis and against
a numpy composition of the model's force; the full and linear plants against it; simulations with
ellipticity, power modulation and (technical-noise) offsets against direct integration; the
per-particle stepper against the shared one, and its independence of threads and chunking.
"""

import math

import casadi as ca
import numba
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from testkit import MODELS

from saddlectl import load_model
from saddlectl.drive import Drive
from saddlectl.errors import ConfigError
from saddlectl.linear.lab import modified_lab_dynamics
from saddlectl.simulator import core
from saddlectl.simulator.core import simulate
from saddlectl.simulator.plant import INPUTS, PARAMETERS, plant_function
from saddlectl.studies import map_tasks as maps
from saddlectl.symbolic.casadi_model import ellipse_scales, perturbed_optical_force


# ----------------------------------------------------------------------------------- helpers
def composed_force(model, r, theta, power_scale, ellipticity, offset):
    """p D^-1 F(D^-1 (r - d), theta) / (s_x s_y) in numpy, from the model's optical force."""
    sx = math.sqrt((1 + ellipticity) / (1 - ellipticity))
    scales = np.array([sx, 1 / sx, 1.0])
    shifted = np.asarray(r, float) - np.array([offset[0], offset[1], 0.0])
    return power_scale * model.symbolic.force(shifted / scales, theta) / scales / (scales[0] * scales[1])


def composed_rhs(model, s, theta, power_scale, ellipticity, offset):
    """ds/dt with the composed force, no external force."""
    force = composed_force(model, s[:3], theta, power_scale, ellipticity, offset)
    return np.concatenate([s[3:], force / model.mass_kg - model.damping_rate_per_s * s[3:]])


def random_states(model, rng, n):
    states = np.tile(model.equilibrium_state, (n, 1))
    states[:, :3] += rng.normal(size=(n, 3)) * 0.2 * model.beam.waist_m
    states[:, 3:] = rng.normal(size=(n, 3)) * 0.05
    return states


class ConstantStream:
    """Technical noise: the same values at every step (phase, rin, dx, dy per particle)."""

    def __init__(self, values):
        self.values = np.asarray(values, float)

    def draw(self, n_steps):
        return np.broadcast_to(self.values, (n_steps, *self.values.shape)).copy()


class GaussianStream:
    """Technical noise: independent normal values per step, one numpy stream per particle."""

    def __init__(self, seed_sequences, scale):
        self.rngs = [np.random.default_rng(s) for s in seed_sequences]
        self.scale = np.asarray(scale, float)

    def draw(self, n_steps):
        return np.stack([r.normal(size=(n_steps, 4)) for r in self.rngs], axis=1) * self.scale


class FakeNoise:
    """A TechnicalNoise-like object: ``active`` and ``generator(...)``, recording its calls."""

    def __init__(self, *, values=None, scale=None, active=True, description="fake noise"):
        self.values, self.scale = values, scale
        self.active, self.description = active, description
        self.calls = []

    def generator(self, *, dt_s, duration_s, seed_sequences):
        self.calls.append((dt_s, duration_s, list(seed_sequences)))
        if self.values is not None:
            return ConstantStream(np.broadcast_to(self.values, (len(seed_sequences), 4)))
        return GaussianStream(seed_sequences, self.scale)


# ------------------------------------------------------------------------ (a) the shared helper
def test_helper_reproduces_the_analysis_and_is_the_ideal_force_when_unperturbed(table1):
    rng = np.random.default_rng(1)
    s, theta = ca.SX.sym("s", 6), ca.SX.sym("theta")
    p, e = ca.SX.sym("p"), ca.SX.sym("e")
    d = ca.SX.sym("d", 2)
    force = ca.Function("f", [s, theta, p, e, d], [perturbed_optical_force(
        table1.symbolic.optical_force, s[:3], theta, power_scale=p, ellipticity=e,
        offset_m=(d[0], d[1]))])
    dynamics = modified_lab_dynamics(table1)
    for state in random_states(table1, rng, 5):
        th, ps, es = rng.uniform(0, 2 * np.pi), rng.uniform(0.5, 1.5), rng.uniform(-0.3, 0.3)
        got = np.asarray(force(state, th, ps, es, [0, 0])).ravel()
        want = (np.asarray(dynamics(state, th, np.zeros(3), ps, es)).ravel()[3:]
                + table1.damping_rate_per_s * state[3:]) * table1.mass_kg
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
        ideal = table1.symbolic.force(state[:3], th)
        np.testing.assert_array_equal(np.asarray(force(state, th, 1.0, 0.0, [0, 0])).ravel(), ideal)
        # a whole-beam offset: the ideal force at r - d
        dx, dy = rng.normal(size=2) * 1e-7
        np.testing.assert_allclose(np.asarray(force(state, th, 1.0, 0.0, [dx, dy])).ravel(),
                                   table1.symbolic.force(state[:3] - [dx, dy, 0], th),
                                   rtol=1e-13, atol=1e-13 * np.abs(ideal).max())
    # plain neutral numbers leave every operation out: the very same expression
    r = ca.SX.sym("r", 3)
    plain = perturbed_optical_force(table1.symbolic.optical_force, r, theta)
    assert str(plain) == str(table1.symbolic.optical_force(r, theta))
    assert ellipse_scales(0.2)[0] * ellipse_scales(0.2)[1] == pytest.approx(1.0, rel=1e-15)


def test_the_equilibrium_does_not_move_with_power_or_ellipticity(table1):
    """F_pert(0, 0, z_eq) = p D^-1 F(0, 0, z_eq) / (s_x s_y) = 0: the on-axis force vanishes."""
    near = table1.equilibrium_state[:3] + 1e-8
    scale = np.abs(table1.symbolic.force(near, 0.3)).max()
    for th, p, e in ((0.3, 0.7, 0.2), (1.9, 1.4, -0.35), (2.5, 1.0, 0.0)):
        force = composed_force(table1, table1.equilibrium_state[:3], th, p, e, (0.0, 0.0))
        assert np.abs(force).max() < 1e-9 * scale


# ------------------------------------------------------------------------------- (b) the plants
def test_full_plant_is_the_composed_force(table1):
    rng = np.random.default_rng(2)
    assert PARAMETERS[-1] == "ellipticity" and INPUTS == ("theta_rad", "power_scale", "dx_m", "dy_m")
    for e in (0.0, 0.15, -0.3):
        plant = plant_function(table1, "full", ellipticity=e)
        assert plant.parameters[PARAMETERS.index("ellipticity")] == e
        for state in random_states(table1, rng, 4):
            u = [rng.uniform(0, 2 * np.pi), rng.uniform(0.5, 1.5), *(rng.normal(size=2) * 1e-7)]
            f = rng.normal(size=3) * 1e-15
            got = np.asarray(plant(state, u, f)).ravel()
            want = composed_rhs(table1, state, u[0], u[1], e, u[2:])
            want[3:] += f / table1.mass_kg
            np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-12 * np.abs(want).max())


def test_linear_plant_is_the_first_order_expansion_exact_in_theta_and_power(table1):
    rng = np.random.default_rng(3)
    e = 0.12
    full = plant_function(table1, "full", ellipticity=e)
    linear = plant_function(table1, "linear", ellipticity=e)
    s, u, f = ca.SX.sym("s", 6), ca.SX.sym("u", 4), ca.SX.sym("f", 3)
    rhs = full(s, u, f)
    jacobians = ca.Function("j", [s, u, f], [ca.jacobian(rhs, s), ca.jacobian(rhs, u[2:4]),
                                             ca.jacobian(rhs, f)])
    s_eq = table1.equilibrium_state
    for state in random_states(table1, rng, 4):
        th, p = rng.uniform(0, 2 * np.pi), rng.uniform(0.5, 1.5)
        d, force = rng.normal(size=2) * 1e-7, rng.normal(size=3) * 1e-15
        j_s, j_d, b = (np.asarray(m) for m in jacobians(s_eq, [th, p, 0, 0], np.zeros(3)))
        want = j_s @ (state - s_eq) + j_d @ d + b @ force
        got = np.asarray(linear(state, [th, p, *d], force)).ravel()
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-11 * np.abs(want).max())
        # exact in theta and the power scale: equal to the full plant to first order
        small = s_eq + (state - s_eq) * 1e-4
        full_small = np.asarray(full(small, [th, p, *(d * 1e-4)], force * 1e-4)).ravel()
        lin_small = np.asarray(linear(small, [th, p, *(d * 1e-4)], force * 1e-4)).ravel()
        np.testing.assert_allclose(lin_small, full_small, rtol=1e-3, atol=1e-6 * np.abs(full_small).max())


def test_a_bad_ellipticity_is_a_config_error(table1):
    with pytest.raises(ConfigError, match=r"ellipticity: got 1\.0, expected a number in \(-1, 1\)"):
        plant_function(table1, "full", ellipticity=1.0)


# --------------------------------------------------------- (c) simulations vs direct integration
def _reference(model, drive, e, initial, times, technical=(0.0, 0.0, 0.0, 0.0)):
    phase, rin, dx, dy = technical

    def rhs(t, s):
        theta = float(drive.theta(t)) + phase
        power = float(drive.power_scale(t)) * (1.0 + rin)
        return composed_rhs(model, s, theta, power, e, (dx, dy))

    out = []
    for s0 in initial:
        sol = solve_ivp(rhs, (0.0, times[-1]), s0, method="DOP853", t_eval=times, rtol=1e-12,
                        atol=np.r_[np.full(3, 1e-20), np.full(3, 1e-14)])
        out.append(sol.y.T)
    return np.stack(out, axis=1)  # (time, particle, 6)


def _noise_free(monkeypatch):
    """No force noise in simulate (its diffusion from white_force_psd)."""
    monkeypatch.setattr(core, "white_force_psd", lambda model, recoil: np.zeros(3))


@pytest.mark.parametrize("plant", ["full", "linear"])
def test_ellipticity_power_modulation_and_offsets_agree_with_direct_integration(
        table1, monkeypatch, plant):
    """Third-order convergence to solve_ivp of the composed dynamics (the SRA3 drift is Kutta's)."""
    _noise_free(monkeypatch)
    model = table1
    omega = 1.5 * model.omega_c_closed_form()
    drive = Drive(omega, power_depth=0.2, power_frequency_hz=2.5e5)
    e, duration = 0.08, 4e-6
    rng = np.random.default_rng(4)
    initial = np.tile(model.equilibrium_state, (2, 1))
    initial[:, :3] += rng.normal(size=(2, 3)) * 5e-8
    technical = (0.3, 0.05, 4e-8, -3e-8)
    times = np.linspace(0.0, duration, 5)
    cases = [((0.0,) * 4, False), (technical, FakeNoise(values=technical))]
    for values, noise in cases:
        want = _reference(model, drive, e, initial, times, values)
        if plant == "linear":  # the plant is the first-order expansion: compare the deviations
            want = None
        errors = []
        for dt in (2e-9, 1e-9):
            ds = simulate(model, omega=drive, duration_s=duration, dt_s=dt, n_particles=2, seed=0,
                          plant=plant, initial=initial, save_every=round(duration / 4 / dt),
                          ellipticity=e, technical_noise=noise)
            got = np.concatenate([ds["position"].values, ds["velocity"].values], axis=2)
            if want is None:
                want = _linear_reference(model, drive, e, initial, times, values)
            scale = np.abs(want - model.equilibrium_state).max(axis=(0, 1))
            errors.append(np.max(np.abs(got - want) / scale))
        assert errors[1] < 1e-8, errors  # relative to the motion's amplitude
        assert errors[0] / errors[1] > 5, errors  # order 3: a factor of 8 per halving


def _linear_reference(model, drive, e, initial, times, technical):
    """solve_ivp of the linear plant's own expansion (J from CasADi, same formula as the plant)."""
    phase, rin, dx, dy = technical
    full = plant_function(model, "full", ellipticity=e)
    s, u = ca.SX.sym("s", 6), ca.SX.sym("u", 4)
    rhs = full(s, u, np.zeros(3))
    jac = ca.Function("j", [s, u], [ca.jacobian(rhs, s), ca.jacobian(rhs, u[2:4])])
    s_eq = model.equilibrium_state

    def deriv(t, state):
        th = float(drive.theta(t)) + phase
        power = float(drive.power_scale(t)) * (1.0 + rin)
        j_s, j_d = (np.asarray(m) for m in jac(s_eq, [th, power, 0.0, 0.0]))
        return j_s @ (state - s_eq) + j_d @ np.array([dx, dy])

    out = []
    for s0 in initial:
        sol = solve_ivp(deriv, (0.0, times[-1]), s0, method="DOP853", t_eval=times, rtol=1e-12,
                        atol=np.r_[np.full(3, 1e-20), np.full(3, 1e-14)])
        out.append(sol.y.T)
    return np.stack(out, axis=1)


def test_the_imperfections_change_the_motion(table1, monkeypatch):
    """The comparison above is not blind: each imperfection moves the trajectory."""
    _noise_free(monkeypatch)
    model = table1
    omega = 1.5 * model.omega_c_closed_form()
    initial = np.tile(model.equilibrium_state, (1, 1))
    initial[:, :3] += 5e-8
    kwargs = dict(duration_s=4e-6, dt_s=2e-9, n_particles=1, seed=0, initial=initial,
                  save_every=500)
    ideal = simulate(model, omega=omega, **kwargs)["position"].values
    for extra in (dict(ellipticity=0.08), dict(omega=Drive(omega, power_depth=0.2,
                                                           power_frequency_hz=2.5e5)),
                  dict(technical_noise=FakeNoise(values=(0, 0, 4e-8, 0)))):
        moved = simulate(model, **{"omega": omega, **kwargs, **extra})["position"].values
        assert np.abs(moved - ideal).max() > 1e-3 * np.abs(ideal - model.equilibrium_state[:3]).max()


# ------------------------------------------------------------- (d) the per-particle stepper
def test_zero_technical_noise_gives_the_shared_path_trajectories(table1):
    omega = 1.5 * table1.omega_c_closed_form()
    drive = Drive(omega, 0.1, 3e5, power_depth=0.1, power_frequency_hz=2e5)
    kwargs = dict(omega=drive, duration_s=2e-6, dt_s=1e-9, n_particles=5, seed=7, save_every=200,
                  ellipticity=0.1)
    for plant in ("full", "linear"):
        shared = simulate(table1, plant=plant, technical_noise=False, **kwargs)
        zero = FakeNoise(values=(0.0, 0.0, 0.0, 0.0))
        per_particle = simulate(table1, plant=plant, technical_noise=zero, **kwargs)
        a, b = shared["position"].values, per_particle["position"].values
        # the two variants stage the divisions differently: equal to rounding (bitwise in practice)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12 * np.abs(a).max())
        assert shared.attrs["technical_noise"] == "none"
        assert per_particle.attrs["technical_noise"] == "fake noise"


def test_technical_noise_is_independent_of_threads_and_chunking(table1, monkeypatch):
    omega = 1.5 * table1.omega_c_closed_form()
    kwargs = dict(omega=omega, duration_s=2e-6, dt_s=1e-9, n_particles=9, seed=11, save_every=50,
                  plant="full")
    scale = (0.02, 0.01, 2e-8, 2e-8)
    threads = numba.get_num_threads()
    runs = []
    try:
        for n_threads, max_values in ((1, core.MAX_NOISE_VALUES), (2, core.MAX_NOISE_VALUES),
                                      (2, 4 * 9 * 37)):
            numba.set_num_threads(min(n_threads, numba.config.NUMBA_NUM_THREADS))
            monkeypatch.setattr(core, "MAX_NOISE_VALUES", max_values)
            runs.append(simulate(table1, technical_noise=FakeNoise(scale=scale), **kwargs))
    finally:
        numba.set_num_threads(threads)
    for ds in runs[1:]:
        np.testing.assert_array_equal(ds["position"].values, runs[0]["position"].values)
        np.testing.assert_array_equal(ds["velocity"].values, runs[0]["velocity"].values)
    quiet = simulate(table1, technical_noise=False, **kwargs)["position"].values
    assert not np.array_equal(quiet, runs[0]["position"].values)


def test_technical_noise_streams_are_new_children_of_the_root_seed(table1):
    omega = 1.5 * table1.omega_c_closed_form()
    kwargs = dict(omega=omega, duration_s=1e-7, dt_s=1e-9, n_particles=3, seed=5)
    noise = FakeNoise(values=(0.0, 0.0, 0.0, 0.0))
    with_noise = simulate(table1, technical_noise=noise, **kwargs)
    (dt, duration, seeds), = noise.calls
    assert (dt, duration) == (1e-9, 1e-7)
    assert [s.spawn_key for s in seeds] == [(3 + 2 + i,) for i in range(3)]  # after 3 + 2
    assert all(s.entropy == 5 for s in seeds)
    # the other streams (initial states, Brownian forces) are those of a run without it
    without = simulate(table1, technical_noise=False, **kwargs)
    np.testing.assert_array_equal(with_noise["position"].values[0], without["position"].values[0])
    np.testing.assert_allclose(with_noise["position"].values, without["position"].values,
                               rtol=0, atol=1e-12 * np.abs(without["position"].values).max())


def test_technical_noise_option(table1, monkeypatch):
    omega = 1.5 * table1.omega_c_closed_form()
    kwargs = dict(omega=omega, duration_s=1e-7, dt_s=1e-9, n_particles=2, seed=5)
    inactive = FakeNoise(values=(0.1, 0.1, 1e-8, 1e-8), active=False)
    ds = simulate(table1, technical_noise=inactive, **kwargs)
    assert inactive.calls == [] and ds.attrs["technical_noise"] == "none"
    with pytest.raises(ConfigError, match="technical_noise: got 'setup', expected True, False or "):
        simulate(table1, technical_noise="setup", **kwargs)

    class WrongShape(FakeNoise):
        def generator(self, **kwargs):
            return ConstantStream(np.zeros((3, 4)))

    with pytest.raises(ConfigError, match=r"technical_noise: draw\(100\) returned shape \(100, 3, 4\), "
                                          r"expected \(100, 2, 4\)"):
        simulate(table1, technical_noise=WrongShape(), **kwargs)
    # technical_noise=True asks the setup's model: saddlectl.physics.technical_noise
    fake = FakeNoise(values=(0.0, 0.0, 0.0, 0.0), description="from the setup")
    asked = []
    monkeypatch.setattr("saddlectl.simulator.core.setup_technical_noise",
                        lambda setup: asked.append(setup) or fake)
    ds = simulate(table1, **kwargs)
    assert asked == [table1.setup] and ds.attrs["technical_noise"] == "from the setup"
    ds = simulate(table1, technical_noise=False, **kwargs)
    assert len(asked) == 1 and ds.attrs["technical_noise"] == "none"


def test_the_setups_technical_noise_is_applied_and_reproducible(monkeypatch):
    """With the real noise model (the setup's ``noise`` section): per-particle path, recorded,
    bit for bit the same for 1 and 2 threads and another chunking of the draws."""
    model = load_model(MODELS / "paper_table1.yaml", {
        "noise.rotation_phase.psd": "1e-12 rad^2/Hz", "noise.relative_intensity.psd": "1e-10 1/Hz",
        "noise.pointing.psd": "1e-26 m^2/Hz"})
    kwargs = dict(omega=1.5 * model.omega_c_closed_form(), duration_s=1e-6, dt_s=1e-9,
                  n_particles=6, seed=2, save_every=100)
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = simulate(model, **kwargs)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        monkeypatch.setattr(core, "MAX_NOISE_VALUES", 4 * 6 * 29)
        two = simulate(model, **kwargs)
    finally:
        numba.set_num_threads(threads)
    np.testing.assert_array_equal(one["position"].values, two["position"].values)
    assert one.attrs["technical_noise"].startswith("rotation_phase: white, 1e-12 rad^2/Hz; ")
    quiet = simulate(model, technical_noise=False, **kwargs)
    assert quiet.attrs["technical_noise"] == "none"
    assert not np.array_equal(quiet["position"].values, one["position"].values)


# ------------------------------------------------- (e) power modulation, (f) the map Monte Carlo
def test_power_modulated_drive_is_accepted_and_recorded(table1):
    omega = 1.5 * table1.omega_c_closed_form()
    drive = Drive(omega, power_depth=0.3, power_frequency_hz=1e5)
    ds = simulate(table1, omega=drive, duration_s=1e-6, dt_s=2e-9, n_particles=2, seed=1,
                  save_every=50, ellipticity=0.05)
    assert ds.attrs["schedule"] == drive.description and "power (1 + 0.3 cos" in drive.description
    assert ds.attrs["ellipticity"] == 0.05
    np.testing.assert_array_equal(ds["power_scale"].values, drive.power_scale(ds["time"].values))
    assert bool(ds["survived"].all())


def test_map_monte_carlo_with_ellipticity_and_power_modulation_is_ok(table1):
    oc = table1.omega_c_closed_form()
    base = maps.point_setup(table1.setup.model_dump_json(), {
        "modulation.power_frequency": 2e5}).model_dump_json()
    grid = maps.MapGrid(base, "beam.ellipticity", "modulation.power_depth", oc, 1.5 * oc)
    out = maps.map_monte_carlo(maps.MapPoint(grid, 0.1, 0.1, seed=3, n_particles=2, duration_s=2e-6,
                                             dt_s=1e-8, plant="linear"))
    assert out["status"] == "ok" and out["survival_fraction"] == 1.0
