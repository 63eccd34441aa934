"""Tests of the sampled lab-frame plant and the Van Loan routine (:mod:`saddlectl.linear.sampled`).

Setup: ``models/paper_feedback.yaml``, fs = 10 MHz, Omega = pi fs / 12 (12 samples per half-turn,
1.49 Omega_c). Matrices are compared in units where they are O(1): positions in m, velocities in
units of the rate (Omega or the trap's rate scale) times m, so a relative tolerance of ~1e-13 is
a few hundred roundings of the exponentials and compositions.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import linalg, signal
from testkit import MODELS

from saddlectl import load_model
from saddlectl.drive import Drive
from saddlectl.errors import ConfigError
from saddlectl.frames import ROTATION_GENERATOR
from saddlectl.linalg.van_loan import van_loan
from saddlectl.linear import sampled as discretization
from saddlectl.linear.gaussian import LinearGaussianModel
from saddlectl.linear.sampled import (
    SampledLabPlant,
    discretize_lab_plant,
    sampled_lab_plant,
)
from saddlectl.protocols.protocol import Protocol

FS = 10e6
N = 12
OMEGA = math.pi * FS / N
SLEW = 1e13  # rad/s^2


@pytest.fixture(scope="module")
def model():
    return load_model(MODELS / "paper_feedback.yaml")


@pytest.fixture(scope="module")
def lgm(model):
    return LinearGaussianModel(model)


def rel(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def scaled(plant: SampledLabPlant, rate: float):
    """(A_d, B_d, W_d) in units of m and m * rate (velocities): O(1) entries."""
    d = np.array([1.0] * 3 + [rate] * 3)
    return (plant.A_d / d[:, None] * d[None, :], plant.B_d / d[:, None],
            plant.W_d / np.outer(d, d))


def random_generator(rng, n, scale=1.0):
    return scale * rng.standard_normal((n, n)) / math.sqrt(n)


# ------------------------------------------------------------------------------------------------
# the Van Loan routine
# ------------------------------------------------------------------------------------------------


def test_van_loan_noise_integral_against_gauss_legendre_quadrature():
    # int_0^tau e^{A s} N e^{A' s} ds = e^{A tau} F, F the integral block of (-A, N, A'); the
    # integrand is entire and ||A tau|| ~ 1, so 40 Gauss-Legendre nodes are exact to rounding
    rng = np.random.default_rng(0)
    a = random_generator(rng, 6)
    g = rng.standard_normal((6, 3))
    noise = g @ g.T
    tau = 0.7
    blocks = van_loan(-a, noise, tau, s=a.T)
    got = linalg.expm(a * tau) @ blocks.integral
    nodes, weights = np.polynomial.legendre.leggauss(40)
    ref = np.zeros((6, 6))
    for x, wt in zip(nodes, weights, strict=True):
        s = 0.5 * tau * (x + 1)
        e = linalg.expm(a * s)
        ref += 0.5 * tau * wt * e @ noise @ e.T
    assert rel(got, ref) < 1e-13  # found 7e-16
    assert rel(blocks.exponential, linalg.expm(-a * tau)) < 1e-13


def test_van_loan_turning_input_against_gauss_legendre_quadrature():
    # the force seen from the turning frame: int_0^tau e^{A (tau - s)} B e^{S s} ds, S = -J
    rng = np.random.default_rng(1)
    a = random_generator(rng, 6)
    b = rng.standard_normal((6, 3))
    tau = 0.4
    got = van_loan(a, b, tau, s=-ROTATION_GENERATOR).integral
    nodes, weights = np.polynomial.legendre.leggauss(40)
    ref = np.zeros((6, 3))
    for x, wt in zip(nodes, weights, strict=True):
        s = 0.5 * tau * (x + 1)
        ref += 0.5 * tau * wt * linalg.expm(a * (tau - s)) @ b @ linalg.expm(-ROTATION_GENERATOR * s)
    assert rel(got, ref) < 1e-13  # found 4e-16


def test_van_loan_is_batched():
    rng = np.random.default_rng(2)
    a = np.stack([random_generator(rng, 4) for _ in range(5)])
    b = rng.standard_normal((4, 2))
    batch = van_loan(a, b, 0.3)
    for j in range(5):
        one = van_loan(a[j], b, 0.3)
        assert np.allclose(batch.exponential[j], one.exponential, rtol=1e-15, atol=1e-15)
        assert np.allclose(batch.integral[j], one.integral, rtol=1e-15, atol=1e-15)
    with pytest.raises(ConfigError, match="van_loan"):
        van_loan(np.zeros((3, 3)), np.zeros((4, 1)), 1.0)


def test_zero_order_hold_against_scipy_cont2discrete():
    # time-invariant generic case
    rng = np.random.default_rng(3)
    a = random_generator(rng, 6)
    b = rng.standard_normal((6, 3))
    ad, bd, *_ = signal.cont2discrete((a, b, np.eye(6), np.zeros((6, 3))), 0.25, method="zoh")
    zoh = van_loan(a, b, 0.25)
    assert rel(zoh.exponential, ad) < 1e-13  # found 2e-16
    assert rel(zoh.integral, bd) < 1e-13


@pytest.mark.parametrize("exact", [True, False])
def test_plant_at_rest_is_the_zero_order_hold_of_the_lab_jacobian(lgm, exact):
    # Omega = 0: the lab plant is time invariant, J = J(theta0); one sample is the ZOH of (J, B)
    # (exact route at Omega = 0, or a single midpoint piece)
    theta0 = 0.4
    rest = Protocol.switching([0.0], [2e-6], slew_limit_rad_s2=SLEW, omega_max_rad_s=1e7,
                              theta0_rad=theta0)
    plant = sampled_lab_plant(lgm, rest.drive, FS, 3, substeps=1, exact_constant_omega=exact)
    w = lgm.series.rate_scale_rad_s
    d = np.array([1.0] * 3 + [w] * 3)
    jac = lgm.A(np.asarray(theta0))
    ad, bd, *_ = signal.cont2discrete((jac / d[:, None] * d[None, :] / w, lgm.input_matrix / d[:, None],
                                       np.eye(6), np.zeros((6, 3))), w / FS, method="zoh")
    a_s, b_s, _ = scaled(plant, w)
    for k in range(3):
        assert rel(a_s[k], ad) < 1e-13  # found 7e-16
        assert rel(b_s[k] * w, bd) < 1e-13
    assert plant.omega_rad_s is None and plant.rotating is None
    assert plant.thetas_rad == pytest.approx([theta0] * 3, abs=1e-15)


# ------------------------------------------------------------------------------------------------
# one plant for the periodic LQG and the MPC
# ------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def constant(model):
    theta0 = 0.3
    protocol = Protocol(np.array([0.0, 5e-6]), np.array([OMEGA, OMEGA]), omega_max_rad_s=2 * OMEGA,
                        slew_limit_rad_s2=SLEW, theta0_rad=theta0)
    periodic = discretize_lab_plant(model, OMEGA, FS, n_samples=2 * N, theta0_rad=theta0)
    return protocol, periodic


def test_protocol_plant_at_constant_omega_is_the_periodic_plant(lgm, constant):
    # the exact route of sampled_lab_plant (from the LinearGaussianModel's Fourier series of the
    # lab Jacobian) against discretize_lab_plant (from the symbolic lab Jacobian): the two
    # Jacobians agree to ~2e-16, the rest is rounding
    protocol, periodic = constant
    plant = sampled_lab_plant(lgm, protocol.drive, FS, 2 * N)
    for got, ref in zip(scaled(plant, OMEGA), scaled(periodic, OMEGA), strict=True):
        assert rel(got, ref) < 1e-12  # found 3e-16
    assert plant.thetas_rad == pytest.approx(periodic.thetas_rad, abs=1e-14)
    assert np.allclose(plant.V_d, periodic.V_d, rtol=1e-15, atol=0)
    assert np.allclose(plant.times_s, np.arange(2 * N) / FS, rtol=1e-15, atol=0)


def test_midpoint_substeps_converge_to_the_periodic_plant_at_second_order(lgm, constant):
    protocol, periodic = constant
    errors = []
    for substeps in (4, 8, 16):
        plant = sampled_lab_plant(lgm, protocol.drive, FS, N, substeps=substeps, exact_constant_omega=False)
        errors.append([rel(got, ref) for got, ref in zip(scaled(plant, OMEGA),
                                                         scaled(periodic.window(0, N), OMEGA),
                                                         strict=True)])
    errors = np.array(errors)  # (substeps, A/B/W)
    print(f"relative error of (A_d, B_d, W_d) for 4, 8, 16 substeps: {errors}")
    assert np.all(errors[1] < 1e-4)
    ratio = errors[:-1] / errors[1:]
    assert np.all((ratio > 3.5) & (ratio < 4.5))


def test_only_constant_samples_take_the_exact_route(lgm):
    # a ramp from 1 us on: the samples before it are exact, the others the same as without the
    # exact route (bit for bit: the substep path is unchanged)
    w0 = 2.0 * lgm.model.omega_c_closed_form()
    ramp = Protocol(np.array([0.0, 1e-6, 3e-6]), np.array([w0, w0, 0.0]), omega_max_rad_s=3 * w0,
                    slew_limit_rad_s2=SLEW)
    fast = sampled_lab_plant(lgm, ramp.drive, FS, 40)
    slow = sampled_lab_plant(lgm, ramp.drive, FS, 40, exact_constant_omega=False)
    varying = slice(10, 30)  # [1 us, 3 us]
    assert np.array_equal(fast.A_d[varying], slow.A_d[varying])
    assert np.array_equal(fast.W_d[varying], slow.W_d[varying])
    exact = discretize_lab_plant(lgm.model, w0, FS, n_samples=10)
    w = lgm.series.rate_scale_rad_s
    for got, ref in zip(scaled(fast.window(0, 10), w), scaled(exact, w), strict=True):
        assert rel(got, ref) < 1e-12  # found 6e-16
    # beyond the end Omega = 0 (constant): exact and time invariant
    assert rel(fast.A_d[39], fast.A_d[31]) < 1e-14


def test_averaged_noise_is_the_rotation_average(model):
    plant = discretize_lab_plant(model, OMEGA, FS)
    sampler = plant.rotating
    many = sampler.noise_covariance(np.linspace(0.0, 2 * math.pi, 64, endpoint=False)).mean(axis=0)
    d = np.array([1.0] * 3 + [OMEGA] * 3)
    avg = sampler.averaged_noise_covariance()
    assert rel(avg / np.outer(d, d), many / np.outer(d, d)) < 1e-13  # found 8e-16


def test_plant_methods_and_former_names(model, lgm, constant):
    protocol, periodic = constant
    # the MPC's former names (Ad, Bd, Qd, dt_s) were removed before 1.0 (CHANGELOG)
    assert not any(hasattr(periodic, old) for old in ("Ad", "Bd", "Qd", "dt_s"))
    assert periodic.sample_period_s == 1 / FS
    # span: the same samples computed again; window: a slice of the stored ones
    again = periodic.span(5, 4)
    assert np.allclose(again.A_d, periodic.A_d[5:9], rtol=1e-14, atol=0)
    assert again.k0 == 5 and periodic.window(5, 9).k0 == 5
    assert np.array_equal(periodic.window(5, 9).thetas_rad, periodic.thetas_rad[5:9])
    assert periodic.periodic_samples == N and periodic.rigidity_defect < 1e-12
    # a protocol plant has no rotating-frame part
    ltv = sampled_lab_plant(lgm, protocol.drive, FS, 3)
    with pytest.raises(ConfigError, match="time-varying Omega"):
        ltv.span(0, 2)
    with pytest.raises(ConfigError, match="time-varying Omega"):
        _ = ltv.A_rot


def test_bad_inputs(model, lgm, constant):
    protocol, _ = constant
    with pytest.raises(ConfigError, match="n_samples"):
        discretize_lab_plant(model, OMEGA, 10.3e6)
    with pytest.raises(ConfigError, match="positive"):
        discretize_lab_plant(model, -OMEGA, FS)
    with pytest.raises(ConfigError, match="measurement_psd"):
        sampled_lab_plant(lgm, protocol.drive, FS, 3, measurement_psd=[1e-30, 0.0, 1e-30])
    assert discretization.commensurate_period(OMEGA, FS) == N
    assert discretization.commensurate_period(OMEGA, 10.3e6) is None


def test_sampled_lab_plant_takes_a_drive_not_a_protocol(lgm):
    protocol = Protocol(np.array([0.0, 1e-6]), np.array([OMEGA, OMEGA]), omega_max_rad_s=2 * OMEGA,
                        slew_limit_rad_s2=SLEW)
    with pytest.raises(ConfigError, match=r"^drive: got a Protocol, expected a saddlectl.drive.Drive "
                                          r"\(for a Protocol, pass protocol.drive\)"):
        sampled_lab_plant(lgm, protocol, FS, 3)


def test_sampled_plant_of_a_constant_drive_is_the_exact_constant_rate_plant(model, lgm):
    """A constant Drive takes the exact rotating-frame route on every sample: the plant of
    discretize_lab_plant up to the Fourier series of J (built to 1e-10 relative)."""
    plant = sampled_lab_plant(lgm, Drive.constant(OMEGA, theta0_rad=0.3), FS, N)
    exact = discretize_lab_plant(model, OMEGA, FS, n_samples=N, theta0_rad=0.3)
    np.testing.assert_allclose(plant.thetas_rad, exact.thetas_rad, rtol=1e-15)
    for got, want in zip(scaled(plant, OMEGA), scaled(exact, OMEGA), strict=True):
        assert rel(got, want) < 1e-9
    np.testing.assert_array_equal(plant.V_d, exact.V_d)
