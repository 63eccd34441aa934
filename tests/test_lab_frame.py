"""Lab-frame periodic model of the saddle: frames, half-turn sign, closed forms, parametric resonance."""

import math

import numpy as np
import pytest
import scipy.linalg as sla
from numpy.testing import assert_allclose
from scipy import constants as sc
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from scipy.optimize import brentq, linear_sum_assignment
from testkit import MODELS

from saddlectl import load_model
from saddlectl.config.loading import load_setup
from saddlectl.errors import ConfigError
from saddlectl.linear.lab import linearization, modified_lab_dynamics
from saddlectl.physics.field import NUMPY, superposition
from saddlectl.stability import floquet, floquet_batch
from saddlectl.stability.lab_frame import (
    Drive,
    common_period,
    lab_floquet,
    lab_frame_system,
)

TABLE1 = MODELS / "paper_table1.yaml"
HALF_TURN_SIGNS = np.array([-1.0, -1.0, 1.0, -1.0, -1.0, 1.0])  # diag(R(pi), R(pi))


def match(a, b):
    """Largest distance between two multisets of complex numbers under the best pairing."""
    cost = np.abs(np.asarray(a)[:, None] - np.asarray(b)[None, :])
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].max())


def test_lab_jacobian_series_and_rotating_frame_agree_with_the_casadi_model(table1):
    oc = table1.omega_c_closed_form()
    series = linearization(table1).series(0.0)
    assert series.harmonics.tolist() == [0.0, 2.0]
    assert series.theta_period_rad == pytest.approx(math.pi, rel=1e-15)
    s_eq = table1.equilibrium_state
    for theta in (0.0, 0.3, 2.0):
        direct = np.asarray(table1.symbolic.lab_jacobians(s_eq, theta)[0])
        assert_allclose(series(np.array(theta)), direct, rtol=1e-12, atol=1e-12 * np.abs(direct).max())
    # mean-rate frame of the ideal trap: constant and equal to the CasADi rotating-frame Jacobian
    for ratio in (0.5, 1.5):
        system = lab_frame_system(table1, ratio * oc, frame="rotating")
        assert system.lti
        expected = table1.rotating_frame_matrices(ratio * oc)[0]
        got = system.A(np.array([0.0, 0.37e-6, 2.1e-6]))
        for a in got:
            assert_allclose(a, expected, rtol=1e-12, atol=1e-13 * np.abs(expected).max())


@pytest.mark.parametrize("ratio", [0.5, 0.95, 1.5, 3.0])
def test_lab_multipliers_are_signed_rotating_exponentials(table1, ratio):
    """Issue 4 (2a): over a half turn pi/Omega, x_lab = T(pi) x', T(pi) = diag(R(pi), R(pi)) T(0)."""
    omega = ratio * table1.omega_c_closed_form()
    period = math.pi / omega
    system = lab_frame_system(table1, omega, frame="lab")
    assert system.frame == "lab" and system.period_s == pytest.approx(period, rel=1e-14)
    result = system.floquet()
    a_rot = table1.rotating_frame_matrices(omega)[0]
    predicted = np.linalg.eigvals(np.diag(HALF_TURN_SIGNS) @ expm(a_rot * period))
    assert match(result.multipliers, predicted) < 1e-7
    # the transverse exponentials change sign, the axial ones do not
    lam, vectors = np.linalg.eig(a_rot)
    transverse = np.abs(vectors[2]) < 1e-6  # eigenvectors without z component
    signed = np.where(transverse, -1.0, 1.0) * np.exp(lam * period)
    assert match(result.multipliers, signed) < 1e-7
    assert match(result.multipliers, np.exp(lam * period)) > 0.1  # without the sign: wrong
    assert result.growth_rate_per_s == pytest.approx(lam.real.max(), rel=1e-8, abs=1e-6 * omega)


def _floquet_boundary(model, ellipticity=0.0):
    oc = model.omega_c_closed_form()

    def growth(ratio):
        return lab_floquet(model, ratio * oc, ellipticity=ellipticity, frame="lab").growth_rate_per_s

    return brentq(growth, 0.8, 1.2, xtol=1e-10) * oc


def test_lab_frame_boundary_is_the_closed_form_without_scattering(table1_no_scattering):
    """The paper's Omega_c (focal stiffnesses, damping) from lab-frame Floquet theory."""
    m = table1_no_scattering
    assert _floquet_boundary(m) == pytest.approx(m.omega_c_closed_form(), rel=1e-7)


def test_lab_frame_boundary_with_scattering_is_the_z_eq_linearisation(table1):
    assert _floquet_boundary(table1) == pytest.approx(table1.omega_c_numerical(), rel=1e-7)
    assert table1.omega_c_numerical() / table1.omega_c_closed_form() == pytest.approx(0.897, abs=1e-3)


def _stretched_field(beam, r, theta, e):
    sx = math.sqrt((1 + e) / (1 - e))
    sy = 1 / sx
    re, im = superposition(beam, r[0] / sx, r[1] / sy, r[2], theta, NUMPY)
    return np.array([re, im]) / math.sqrt(sx * sy)


def test_ellipticity_transforms_gradient_and_scattering_force_of_the_stretched_field(table1):
    """F_e = D^-1 F(D^-1 r) / (s_x s_y), checked against the stretched field by finite differences."""
    e = 0.2
    beam = table1.beam
    r = np.array([0.11e-6, -0.07e-6, 0.3e-6])
    theta = 0.4
    h = 1e-11
    u0 = _stretched_field(beam, r, theta, e)
    grad = np.empty((2, 3))
    grad_i = np.empty(3)
    for k in range(3):
        dr = np.zeros(3)
        dr[k] = h
        up, um = _stretched_field(beam, r + dr, theta, e), _stretched_field(beam, r - dr, theta, e)
        grad[:, k] = (up - um) / (2 * h)
        grad_i[k] = beam.power_W * ((up**2).sum() - (um**2).sum()) / (2 * h)
    intensity = beam.power_W * (u0**2).sum()
    flow = beam.power_W / beam.wavenumber_per_m * (u0[0] * grad[1] - u0[1] * grad[0])
    poynting = np.array([flow[0], flow[1], intensity])
    expected = (table1.alpha.real / (2 * sc.c * sc.epsilon_0) * grad_i
                + table1.sigma_ext_m2 / sc.c * poynting)
    state = np.concatenate([r, np.zeros(3)])
    acc = np.asarray(modified_lab_dynamics(table1)(state, theta, np.zeros(3), 1.0, e)).ravel()[3:]
    assert_allclose(acc * table1.mass_kg, expected, rtol=1e-6)
    # and e = 0, power scale 1 is the model's own lab dynamics
    plain = np.asarray(table1.symbolic.lab_dynamics(state, theta, np.zeros(3))).ravel()
    same = np.asarray(modified_lab_dynamics(table1)(state, theta, np.zeros(3), 1.0, 0.0)).ravel()
    assert_allclose(same, plain, rtol=1e-14, atol=0)


@pytest.mark.parametrize(("ratio", "drive"), [
    (0.95, dict(ellipticity=0.1)),
    (1.5, dict(ellipticity=0.2)),
    (1.5, dict(rotation_depth=0.2, nu_over_omega=2.0)),   # 2 pi / nu = pi / Omega0
    (1.2, dict(rotation_depth=0.3, nu_over_omega=1.0)),   # 2 pi / nu = 2 pi / Omega0
    (1.5, dict(power_depth=0.4, nu_over_omega=2.0)),
    (1.5, dict(ellipticity=0.1, power_depth=0.2, nu_over_omega=1.0)),
])
def test_lab_and_mean_rate_frames_give_the_same_growth_rate(table1, ratio, drive):
    omega = ratio * table1.omega_c_closed_form()
    drive = dict(drive)
    e = drive.pop("ellipticity", 0.0)
    f = drive.pop("nu_over_omega", 0.0) * omega / (2 * math.pi)
    mod = Drive(omega, drive.get("rotation_depth", 0.0), f if drive.get("rotation_depth") else 0.0,
                drive.get("power_depth", 0.0), f if drive.get("power_depth") else 0.0)
    lab = lab_frame_system(table1, omega, ellipticity=e, modulation=mod, frame="lab")
    rot = lab_frame_system(table1, omega, ellipticity=e, modulation=mod, frame="rotating")
    g_lab, g_rot = lab.floquet().growth_rate_per_s, rot.floquet().growth_rate_per_s
    gamma = table1.damping_rate_per_s
    assert g_lab == pytest.approx(g_rot, rel=1e-7, abs=1e-6 * gamma)


def test_ellipticity_raises_the_stability_boundary(table1):
    """A lab-fixed ellipticity destabilises the trap just above the ideal boundary (0.897 Omega_c)."""
    oc = table1.omega_c_closed_form()
    ideal = lab_floquet(table1, 0.92 * oc, ellipticity=0.0)
    assert ideal.stable and ideal.growth_rate_per_s == pytest.approx(
        -table1.damping_rate_per_s / 2, rel=1e-9)
    assert not lab_floquet(table1, 0.92 * oc, ellipticity=0.2).stable
    assert not lab_floquet(table1, 0.92 * oc, ellipticity=-0.2).stable
    assert lab_floquet(table1, 1.5 * oc, ellipticity=0.2).stable


def _damped_mathieu_growth(omega0, gamma, depth, nu, period):
    """Growth rate of x'' + gamma x' + omega0^2 (1 + depth cos(nu t)) x = 0 by solve_ivp."""

    def rhs(t, y):
        m = y.reshape(2, 2)
        a = np.array([[0.0, 1.0], [-(omega0**2) * (1 + depth * math.cos(nu * t)), -gamma]])
        return (a @ m).ravel()

    sol = solve_ivp(rhs, (0.0, period), np.eye(2).ravel(), method="DOP853", rtol=1e-12,
                    atol=1e-14)
    mono = sol.y[:, -1].reshape(2, 2)
    return float(np.max(np.log(np.abs(np.linalg.eigvals(mono))))) / period


def test_power_modulation_of_the_axial_mode_is_a_damped_mathieu_equation(table1):
    """The axis decouples: P(t) = P (1 + eta cos nu t) gives the damped Mathieu equation for z."""
    omega = 1.5 * table1.omega_c_closed_form()
    wz = math.sqrt(-table1.rotating_frame_matrices(omega)[0][5, 2])
    gamma = table1.damping_rate_per_s
    nu = 2 * wz
    depth = 0.3
    system = lab_frame_system(table1, omega, modulation=Drive(omega, power_depth=depth,
                                                             power_frequency_hz=nu / (2 * math.pi)))
    assert system.frame == "rotating" and system.period_s == pytest.approx(2 * math.pi / nu)
    result = system.floquet()
    expected = _damped_mathieu_growth(wz, gamma, depth, nu, system.period_s)
    assert expected > 0  # inside the first tongue
    assert result.growth_rate_per_s == pytest.approx(expected, rel=1e-6)


def test_parametric_threshold_of_a_gaussian_tweezer_is_two_gamma_over_omega():
    """Landau & Lifshitz, Mechanics, sec. 27: first resonance nu = 2 omega needs eta > 2 gamma / omega."""
    model = load_model(TABLE1, {"beam.modes": [{"p": 0, "l": 0, "amplitude": 1.0}]})
    wx = math.sqrt(-model.rotating_frame_matrices(0.0)[0][3, 0])
    gamma = model.damping_rate_per_s

    def growth(depth):
        drive = Drive(0.0, power_depth=depth, power_frequency_hz=2 * wx / (2 * math.pi))
        return lab_floquet(model, 0.0, modulation=drive).growth_rate_per_s

    threshold = brentq(growth, 1e-3, 0.5, xtol=1e-8)
    assert threshold == pytest.approx(2 * gamma / wx, rel=2e-3)


def test_rotation_modulation_resonates_at_twice_a_rotating_frame_mode(table1):
    """Omega(t) = Omega0 (1 + eps cos nu t) wobbles the saddle: unstable at nu = 2 omega_mode."""
    omega = 1.5 * table1.omega_c_closed_form()
    lam = np.linalg.eigvals(table1.rotating_frame_matrices(omega)[0])
    transverse = np.sort(np.abs(lam.imag[np.abs(lam.imag) > 2 * math.pi * 1e5]))[::2]
    slow = transverse[0]  # 259 kHz at 1.5 Omega_c
    assert slow / (2 * math.pi) == pytest.approx(259.4e3, rel=1e-3)

    def growth(nu, depth=0.1):
        drive = Drive(omega, rotation_depth=depth, rotation_frequency_hz=nu / (2 * math.pi))
        return lab_floquet(table1, omega, modulation=drive).growth_rate_per_s

    assert growth(2 * slow) > 0
    assert growth(1.35 * slow) < 0 and growth(2.7 * slow) < 0
    assert growth(2 * slow, depth=0.0) == pytest.approx(-table1.damping_rate_per_s / 2, rel=1e-8)


def test_batched_columns_agree_with_the_floquet_of_each_system(table1):
    """floquet_batch of systems (a map column at once) = PeriodicLinearModel.floquet point by point."""
    oc = table1.omega_c_closed_form()
    systems = [lab_frame_system(table1, r * oc, ellipticity=e) for e in (0.0, 0.15)
               for r in (0.4, 0.93, 1.7)]
    systems += [lab_frame_system(table1, 1.5 * oc, modulation=Drive(1.5 * oc, 0.2, f))
                for f in (2.2e5, 5.2e5)]
    systems += [lab_frame_system(table1, 1.5 * oc, modulation=Drive(1.5 * oc, power_depth=0.3,
                                                                   power_frequency_hz=1.2e5))]
    assert {s.frame for s in systems} == {"lab", "rotating"} and any(s.lti for s in systems)
    batch = floquet_batch(systems)
    for k, system in enumerate(systems):
        single = system.floquet()
        assert batch.growth_rate_per_s[k] == pytest.approx(single.growth_rate_per_s, rel=1e-9,
                                                            abs=1e-9 * table1.damping_rate_per_s)
        assert batch.max_abs_multiplier[k] == pytest.approx(single.max_abs_multiplier, rel=1e-12)
        assert batch.stable[k] == single.stable
    assert batch.stable.tolist().count(False) >= 3  # unstable points are part of the check


@pytest.mark.parametrize(("ratio", "ellipticity"), [(1.5, 0.1), (0.95, 0.1), (2.5, 0.0)])
def test_floquet_of_the_si_lab_jacobian_needs_no_manual_scaling(table1, ratio, ellipticity):
    """Issue 11: A(t) in SI (m, m/s) has ||A|| ~ omega^2 ~ 3e12 /s while the motion takes ~1 us.

    Unbalanced, the step rule asked for ~1e8 Magnus steps (and refused); balanced it takes ~70, and
    the multipliers agree with a 16x finer integration of the explicitly scaled state
    y = [r, v / omega_s]. Tolerance: the step rule h ||A_balanced|| <= 0.05 gives the monodromy to
    ~1e-11 relative (measured multiplier errors 4e-13 .. 4e-12); a multiplier moves by at most its
    condition number kappa (computed here from the left/right eigenvectors, ~2-3) times that, so
    1e-10 kappa leaves a margin of ~50 -- and is 4 orders below the error of the former workaround
    (200 unbalanced intervals: 6e-7 .. 4e-5).
    """
    omega = ratio * table1.omega_c_closed_form()
    series = linearization(table1).series(ellipticity)
    period = series.theta_period_rad / omega

    def lab_jacobian_si(t):
        return series(omega * np.asarray(t))  # J(theta = Omega t) [1, 1/s, 1/s^2]

    assert np.linalg.norm(lab_jacobian_si(0.0), 2) > 1e12
    with pytest.raises(ConfigError, match="Magnus steps; pass n_intervals"):
        floquet(lab_jacobian_si, period, vectorized=True, balance=False)
    result = floquet(lab_jacobian_si, period, vectorized=True)
    assert result.factors.shape[0] < 200
    system = lab_frame_system(table1, omega, ellipticity=ellipticity, frame="lab")
    assert system.period_s == pytest.approx(period, rel=1e-14)
    n_intervals, substeps = system.discretization()
    reference = system.floquet(n_intervals=16 * n_intervals, substeps=substeps)
    _, left, right = sla.eig(reference.monodromy, left=True)
    kappa = 1.0 / np.abs(np.sum(left.conj() * right, axis=0))
    assert match(result.multipliers, reference.multipliers) < 1e-10 * kappa.max()
    assert result.growth_rate_per_s == pytest.approx(reference.growth_rate_per_s, rel=1e-9)


def test_common_period():
    assert common_period([1.0, 0.5]) == pytest.approx(1.0)
    assert common_period([1.0, 2.0 / 3.0]) == pytest.approx(2.0)
    assert common_period([3.0, 2.0]) == pytest.approx(6.0)
    assert common_period([1.0, 1.0 / math.sqrt(2.0)]) is None
    assert common_period([1.0, 65.0 / 66.0], max_multiple=64) is None
    assert common_period([1.0, 64.0 / 65.0], max_multiple=64) == pytest.approx(64.0)
    with pytest.raises(ConfigError, match="positive finite"):
        common_period([1.0, -1.0])


def test_incommensurate_drive_needs_the_rotating_frame(table1):
    omega = 1.5 * table1.omega_c_closed_form()
    drive = Drive(omega, rotation_depth=0.1, rotation_frequency_hz=omega / (2 * math.pi) / math.sqrt(2))
    with pytest.raises(ConfigError, match="not commensurate"):
        lab_frame_system(table1, omega, modulation=drive, frame="lab")
    auto = lab_frame_system(table1, omega, modulation=drive)
    assert auto.frame == "rotating"
    assert auto.period_s == pytest.approx(1 / drive.rotation_frequency_hz, rel=1e-14)
    both = Drive(omega, rotation_depth=0.1, rotation_frequency_hz=drive.rotation_frequency_hz,
                 power_depth=0.1, power_frequency_hz=drive.rotation_frequency_hz * math.pi)
    with pytest.raises(ConfigError, match="no common period"):
        lab_frame_system(table1, omega, modulation=both)
    with pytest.raises(ConfigError, match="frame: got 'inertial'"):
        lab_frame_system(table1, omega, frame="inertial")
    with pytest.raises(ConfigError, match="needs a frequency > 0"):
        Drive(omega, rotation_depth=0.1)


def test_setup_options_are_validated_and_documented():
    setup = load_setup(TABLE1)
    assert setup.beam.ellipticity == 0.0 and setup.modulation.rotation_depth == 0.0
    s = load_setup(TABLE1, {"beam.ellipticity": 0.1, "modulation.rotation_frequency": "500 kHz",
                            "modulation.rotation_depth": 0.2, "modulation.power_frequency": "0.1 MHz",
                            "modulation.power_depth": 0.05})
    assert s.modulation.rotation_frequency == pytest.approx(5e5)
    assert s.modulation.power_frequency == pytest.approx(1e5)
    drive = Drive.from_setup(s, 1e6)
    assert (drive.rotation_depth, drive.power_depth) == (0.2, 0.05)
    for override, message in [
        ({"modulation.rotation_depth": 0.1}, r"modulation: rotation_depth > 0 needs rotation_frequency"),
        ({"modulation.depth": 0.1}, r"modulation\.depth: unknown key; allowed keys here: power_depth"),
        ({"modulation.power_frequency": "3 m"}, r"modulation\.power_frequency: '3 m' has dimension"),
        ({"beam.ellipticity": 0.95}, r"beam\.ellipticity: got 0\.95 \(SI\), expected a value < 0\.9"),
    ]:
        with pytest.raises(ConfigError, match=message):
            load_setup(TABLE1, override)


def test_theta_of_the_modulated_rotation_is_the_integral_of_omega():
    drive = Drive(2.0e6, rotation_depth=0.3, rotation_frequency_hz=1.7e5)
    t = np.linspace(0.0, 2e-5, 2001)
    theta = drive.theta(t)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (drive.omega(t[1:]) + drive.omega(t[:-1]))
                                                * np.diff(t))])
    assert_allclose(theta, integral, atol=1e-5)


def test_lab_frame_system_refuses_a_non_periodic_drive(table1):
    from saddlectl.drive import Drive
    from saddlectl.errors import ConfigError
    from saddlectl.stability.lab_frame import lab_frame_system

    ramp = Drive.piecewise_linear([0.0, 1e-6], [1e6, 2e6])
    with pytest.raises(ConfigError, match="modulation: got a piecewise_linear drive"):
        lab_frame_system(table1, 1.5e6, modulation=ramp)
