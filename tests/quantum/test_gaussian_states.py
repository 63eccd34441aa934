"""Gaussian quantum states of the motion and their figures of merit (saddlectl.quantum.gaussian_states)."""

import math

import numpy as np
import pytest
from scipy import constants as sc
from scipy import integrate, optimize
from scipy.linalg import expm
from testkit import MODELS

import saddlectl
from saddlectl import load_model
from saddlectl.errors import ConfigError
from saddlectl.quantum import normal_modes
from saddlectl.quantum.gaussian_states import (
    GaussianState,
    UncertaintyStatus,
    figures_of_merit,
    ground_state,
    logarithmic_negativity,
    sample_wigner,
    symplectic_eigenvalues,
    thermal_state,
)

OMEGA_S = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.eye(3), np.zeros((3, 3))]])
HALF_HBAR = sc.hbar / 2


@pytest.fixture(scope="module")
def saddle():
    """The feedback setup at 1e-9 mbar, Omega = 1.5 Omega_c, and its normal modes."""
    model = load_model(MODELS / "paper_feedback.yaml", {"gas.pressure": "1e-9 mbar"})
    omega = 1.5 * model.omega_c_closed_form()
    return model, omega, normal_modes(model, omega)


def _tolerance(modes):
    """Rounding of quantities built through S: eps cond(S_balanced)^2 (S in balanced units)."""
    s = modes.symplectic
    d = np.sqrt(np.linalg.norm(s[3:], axis=1).mean() / np.linalg.norm(s[:3], axis=1).mean())
    sb = np.diag([d] * 3 + [1 / d] * 3) @ s
    return 1e3 * np.finfo(float).eps * np.linalg.cond(sb) ** 2


def _random_symplectic(rng, n, scale):
    h = rng.normal(size=(2 * n, 2 * n)) * scale
    return expm(np.block([[np.zeros((n, n)), np.eye(n)], [-np.eye(n), np.zeros((n, n))]])
                @ (h + h.T))


# ---------------------------------------------------------------------- purity, occupations
def test_ground_state_is_pure_and_empty(saddle):
    model, omega, modes = saddle
    tol = _tolerance(modes)
    state = ground_state(modes)
    assert state.uncertainty.status is UncertaintyStatus.PHYSICAL
    np.testing.assert_allclose(state.uncertainty.symplectic_eigenvalues, 1.0, atol=tol)
    assert state.purity() == pytest.approx(1.0, abs=tol)
    np.testing.assert_allclose(state.occupations(modes), 0.0, atol=tol)
    np.testing.assert_allclose(state.squeezing_db(modes), 0.0, atol=10 / math.log(10) * tol)
    # the lab view at any angle is the same state (a rotation of the canonical coordinates)
    lab = GaussianState.from_lab(state.state_covariance(frame="lab"), theta_rad=0.0,
                                 omega_rad_s=omega, mass_kg=model.mass_kg)
    np.testing.assert_allclose(lab.occupations(modes), 0.0, atol=tol)
    turned = ground_state(modes, theta_rad=0.7).in_frame("lab")
    assert turned.frame == "lab" and turned.purity() == pytest.approx(1.0, abs=tol)
    np.testing.assert_allclose(turned.in_frame("rotating").covariance, state.covariance,
                               rtol=1e-12, atol=1e-12 * np.abs(state.covariance).max())


def test_purity_of_any_symplectic_transform_of_the_vacuum(saddle):
    _, _, modes = saddle
    rng = np.random.default_rng(7)
    for scale in (0.05, 0.3):
        s_r = _random_symplectic(rng, 3, scale)
        state = GaussianState.from_mode_covariance(modes, HALF_HBAR * s_r @ s_r.T)
        tol = _tolerance(modes) * np.linalg.cond(s_r) ** 2
        assert state.purity() == pytest.approx(1.0, abs=tol)
        assert state.uncertainty.is_physical
        # purity = (hbar/2)^3 / sqrt(det V) in canonical coordinates (det by slogdet, balanced)
        v = state.canonical_covariance(frame="lab") / HALF_HBAR
        d = (np.diag(v)[3:] / np.diag(v)[:3]) ** 0.25
        scale_v = np.concatenate([d, 1 / d])
        _, logdet = np.linalg.slogdet(scale_v[:, None] * v * scale_v[None, :])
        assert math.exp(-0.5 * logdet) == pytest.approx(1.0, abs=tol)


def test_thermal_modes(saddle):
    _, _, modes = saddle
    n = np.array([0.3, 2.0, 5.5])
    state = thermal_state(modes, occupations=n)
    tol = _tolerance(modes)
    np.testing.assert_allclose(state.occupations(modes), n, rtol=tol, atol=tol)
    assert state.purity() == pytest.approx(np.prod(1 / (2 * n + 1)), rel=tol)
    np.testing.assert_allclose(state.squeezing_db(modes), -10 * np.log10(2 * n + 1), atol=tol)
    hot = thermal_state(modes, temperature_K=1e-4)
    bose = 1 / np.expm1(sc.hbar * modes.frequencies_rad_s / (sc.k * 1e-4))
    np.testing.assert_allclose(hot.occupations(modes), bose, rtol=tol)
    with pytest.raises(ConfigError, match="exactly one of"):
        thermal_state(modes)


# ---------------------------------------------------------------------- squeezing, entanglement
def test_squeezed_vacuum(saddle):
    _, _, modes = saddle
    r, phi = 0.8, 0.4
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    block = rot @ np.diag([math.exp(-2 * r), math.exp(2 * r)]) @ rot.T
    cz = np.eye(6)
    k = 1
    cz[np.ix_([k, 3 + k], [k, 3 + k])] = block
    state = GaussianState.from_mode_covariance(modes, HALF_HBAR * cz)
    tol = _tolerance(modes) * math.exp(4 * r)
    expected = np.zeros(3)
    expected[k] = 20 * r / math.log(10)  # 6.95 dB for r = 0.8
    np.testing.assert_allclose(state.squeezing_db(modes), expected, atol=10 * tol)
    assert state.purity() == pytest.approx(1.0, abs=tol)
    assert state.occupations(modes)[k] == pytest.approx(math.sinh(r) ** 2, rel=tol)


def test_log_negativity_of_a_product_state_and_a_two_mode_squeezed_vacuum(saddle):
    _, _, modes = saddle
    r = 0.6
    # textbook two-mode squeezed vacuum of (q1, q2, p1, p2): nu_- = exp(-2 r), E_N = 2 r
    ch, sh = math.cosh(2 * r), math.sinh(2 * r)
    tmsv = HALF_HBAR * np.block([[np.array([[ch, sh], [sh, ch]]), np.zeros((2, 2))],
                                 [np.zeros((2, 2)), np.array([[ch, -sh], [-sh, ch]])]])
    assert logarithmic_negativity(tmsv) == pytest.approx(2 * r, rel=1e-12)
    np.testing.assert_allclose(symplectic_eigenvalues(tmsv), 1.0, rtol=1e-12)
    for a, b in ((0, 1), (1, 2), (0, 2)):  # including the negative-energy slow mode
        cz = np.eye(6) * HALF_HBAR
        idx = [a, b, 3 + a, 3 + b]
        cz[np.ix_(idx, idx)] = tmsv
        state = GaussianState.from_mode_covariance(modes, cz)
        tol = _tolerance(modes) * math.exp(4 * r)
        assert state.log_negativity(modes, a, b) == pytest.approx(2 * r, abs=tol)
        third = 3 - a - b
        assert state.log_negativity(modes, a, third) == pytest.approx(0.0, abs=tol)
        np.testing.assert_allclose(state.occupations(modes)[[a, b]], math.sinh(r) ** 2, rtol=tol)
    product = thermal_state(modes, occupations=[0.0, 1.0, 0.2])
    np.testing.assert_allclose(figures_of_merit(product, modes).log_negativity, 0.0,
                               atol=_tolerance(modes))
    with pytest.raises(ConfigError, match="two different modes"):
        product.log_negativity(modes, "axial", 2)


# ---------------------------------------------------------------------- coherence length
def test_coherence_length_against_the_density_matrix_of_the_wigner_function(saddle):
    """xi = sqrt(2) hbar s_x / sqrt(det) from rho(X + y/2, X - y/2) = int dp W(X, p) exp(i p y / hbar)."""
    model, omega, modes = saddle
    mass = model.mass_kg
    sx = 2e-12
    sp = 3 * sc.hbar / (2 * sx) / 0.8  # det = (3 hbar/2)^2 with a correlation of 0.6
    c = 0.6 * sx * sp
    det = sx**2 * sp**2 - c**2
    cov = np.diag([sx**2, 1e-22, 1e-22, (sp / mass) ** 2, (sc.hbar / mass) ** 2 / 4e-22,
                   (sc.hbar / mass) ** 2 / 4e-22])
    cov[0, 3] = cov[3, 0] = c / mass
    state = GaussianState.from_lab(cov, theta_rad=0.3, omega_rad_s=omega, mass_kg=mass)
    xi = state.coherence_length_m("x")
    assert xi == pytest.approx(math.sqrt(2) * sc.hbar * sx / math.sqrt(det), rel=1e-12)
    sigma = np.array([[sx**2, c], [c, sp**2]])
    inv = np.linalg.inv(sigma)
    p = np.linspace(-12 * sp, 12 * sp, 4001)

    def rho_abs(big_x, y):
        w = np.exp(-0.5 * (inv[0, 0] * big_x**2 + 2 * inv[0, 1] * big_x * p + inv[1, 1] * p**2))
        return abs(integrate.trapezoid(w * np.exp(1j * p * y / sc.hbar), p))

    for big_x in (0.0, 1.3 * sx):
        ratio = lambda y, bx=big_x: rho_abs(bx, y) / rho_abs(bx, 0.0) - math.exp(-1)  # noqa: E731
        width = optimize.brentq(ratio, 0.1 * xi, 3 * xi, xtol=1e-8 * xi)
        assert width == pytest.approx(xi, rel=1e-7)
    # |rho| along the anti-diagonal: exp(-(x + x')^2 / (8 s_x^2)) = exp(-X^2 / (2 s_x^2))
    assert rho_abs(sx, 0.0) / rho_abs(0.0, 0.0) == pytest.approx(math.exp(-0.5), rel=1e-10)
    # a pure minimum-uncertainty state: xi = 2 sqrt(2) s_x (the axial mode of the ground state
    # is decoupled and pure along z)
    vac = ground_state(modes).in_frame("lab")
    sz = math.sqrt(vac.covariance[2, 2])
    assert vac.coherence_length_m("z") == pytest.approx(2 * math.sqrt(2) * sz, rel=1e-8)


# ---------------------------------------------------------------------- physicality
def test_the_uncertainty_check_refuses_unphysical_covariances(saddle):
    model, omega, modes = saddle
    vac = ground_state(modes)
    with pytest.raises(ConfigError, match=r"uncertainty relation .* expected >= 1"):
        GaussianState.from_rotating(0.9 * vac.covariance, omega_rad_s=omega, mass_kg=model.mass_kg)
    kept = GaussianState.from_rotating(0.9 * vac.covariance, omega_rad_s=omega,
                                       mass_kg=model.mass_kg, allow_unphysical=True)
    assert kept.uncertainty.status is UncertaintyStatus.BELOW_ZERO_POINT
    np.testing.assert_allclose(kept.uncertainty.symplectic_eigenvalues, 0.9, rtol=1e-8)
    assert not figures_of_merit(kept, modes).is_physical
    # a squeezed but minimum-uncertainty lab state passes; beyond it by 1e-6 it fails
    sx2 = 1e-26
    sp2 = HALF_HBAR**2 / sx2
    good = np.diag([sx2] * 3 + [sp2 / model.mass_kg**2] * 3)
    assert GaussianState.from_lab(good, theta_rad=0.0, omega_rad_s=omega,
                                  mass_kg=model.mass_kg).purity() == pytest.approx(1.0, rel=1e-12)
    with pytest.raises(ConfigError, match="below_zero_point"):
        GaussianState.from_lab(good * (1 - 1e-6), theta_rad=0.0, omega_rad_s=omega,
                               mass_kg=model.mass_kg)
    negative = good.copy()
    negative[0, 0] *= -1
    bad = GaussianState.from_lab(negative, theta_rad=0.0, omega_rad_s=omega, mass_kg=model.mass_kg,
                                 allow_unphysical=True)
    assert bad.uncertainty.status is UncertaintyStatus.NOT_POSITIVE
    with pytest.raises(ConfigError, match="not symmetric"):
        GaussianState.from_lab(good + np.diag(np.ones(5) * 1e-20, 1), theta_rad=0.0,
                               omega_rad_s=omega, mass_kg=model.mass_kg)
    with pytest.raises(ConfigError, match="rotation rate"):
        vac.occupations(normal_modes(model, 1.2 * omega))


def test_lqg_closed_loop_state(saddle):
    """The Fig. 9 LQG design's closed-loop covariance is a physical state; figures agree with NormalModes."""
    from saddlectl.control.lqg import design_lti_lqg

    model, omega, modes = saddle
    cov = design_lti_lqg(model, omega, input_weight=100).closed_loop_covariance()[:6, :6]
    state = GaussianState.from_rotating(cov, omega_rad_s=omega, mass_kg=model.mass_kg)
    figs = figures_of_merit(state, modes)
    assert figs.is_physical and np.all(figs.symplectic_eigenvalues > 1)
    np.testing.assert_allclose(figs.occupations, modes.occupations(cov), rtol=1e-12)
    # Fischer's inequality (det V <= product of the modes' 2 x 2 determinants) and
    # det_k <= (hbar (n_k + 1/2))^2 give purity >= prod 1 / (2 n_k + 1), equality for thermal modes
    assert 1 > figs.purity >= np.prod(1 / (2 * figs.occupations + 1)) * (1 - 1e-9)


# ---------------------------------------------------------------------- Wigner sampling
def test_wigner_samples_reproduce_the_predicted_moments_on_the_linear_plant(saddle):
    """Ground state of the normal modes -> Wigner samples -> linear plant vs the linear-Gaussian
    prediction (recoil heating included): every covariance entry within 4 sigma,
    sigma_ij = sqrt((P_ii P_jj + P_ij^2) / (N - 1)) (sqrt(2 / N) relative on the diagonal)."""
    from saddlectl.linear.gaussian import LinearGaussianModel
    from saddlectl.protocols.protocol import Protocol

    model, omega, modes = saddle
    n, duration, dt, every = 20_000, 5e-6, 1e-8, 250
    state = ground_state(modes)  # theta = 0: the simulator's constant drive starts there
    initial = sample_wigner(state, n, seed=11, equilibrium_state=model.equilibrium_state)
    again = sample_wigner(state, 3, seed=11)
    # the simulator holds absolute positions: a deviation is resolved to ulp(z_eq) ~ 5e-23 m
    ulp = np.spacing(np.abs(model.equilibrium_state)).max()
    np.testing.assert_allclose(again, initial[:3] - model.equilibrium_state, rtol=1e-15, atol=ulp)
    ds = saddlectl.simulate(model, omega=omega, duration_s=duration, dt_s=dt, n_particles=n,
                            seed=12, plant="linear", initial=initial, save_every=every)
    assert bool(ds["survived"].all())
    times = ds["time"].values
    protocol = Protocol(np.array([0.0, duration]), np.array([omega, omega]), omega_max_rad_s=omega,
                        slew_limit_rad_s2=1.0)
    predicted = LinearGaussianModel(model).propagate(protocol, times,
                                                     state.state_covariance(frame="lab"))
    lab = np.concatenate([ds["position"].values, ds["velocity"].values], axis=2)
    lab = lab - model.equilibrium_state
    for i in range(times.size):
        p = predicted.covariances[i]
        sim = np.cov(lab[i].T)
        sigma = np.sqrt((np.outer(np.diag(p), np.diag(p)) + p**2) / (n - 1))
        worst = np.max(np.abs(sim - p) / sigma)
        assert worst < 4.0, f"t = {times[i]:.2e} s: a covariance entry is off by {worst:.2f} sigma"
    # the axial mode heats by recoil by ~2 quanta in 5 us; the prediction says how much
    final = GaussianState.from_lab(predicted.covariances[-1], theta_rad=omega * times[-1],
                                   omega_rad_s=omega, mass_kg=model.mass_kg)
    assert final.occupations(modes)[2] > 1.0
