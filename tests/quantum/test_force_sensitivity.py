"""Force sensitivity: the lab-frame response H_0 of the rotating trap, time-averaged PSDs, noise split,
and the tone-injection check on the simulator."""

import math

import numpy as np
import pytest
from scipy import constants as sc
from scipy.integrate import trapezoid
from testkit import MODELS

from saddlectl import load_model
from saddlectl.config.loading import validate
from saddlectl.control.lqg import design_lti_lqg
from saddlectl.errors import ConfigError, SolverError
from saddlectl.frames import rotation
from saddlectl.linalg.magnus import magnus6_nodes, magnus6_step
from saddlectl.quantum.force_sensitivity import (
    force_noise_sources,
    force_sensitivity,
    lab_harmonic_response,
    minimum_force_noise,
    tone_steady_state,
)
from saddlectl.simulator.analysis import lab_psd_from_rotating
from saddlectl.stability.lab_frame import lab_frame_system
from saddlectl.studies.kinds.force_sensitivity import ForceSensitivityParams, check
from saddlectl.verification.force_tone import run_tone_check
from saddlectl.verification.lockin import lockin_noise_variance, lockin_statistics

POSITIONS = np.hstack([np.eye(3), np.zeros((3, 3))])


@pytest.fixture(scope="module")
def uhv():
    """The feedback setup at 1e-9 mbar (the study's setup) and Omega = 1.5 Omega_c."""
    model = load_model(MODELS / "paper_feedback.yaml", {"gas.pressure": "1e-9 mbar"})
    return model, 1.5 * model.omega_c_closed_form()


@pytest.fixture(scope="module")
def uhv_design(uhv):
    model, omega = uhv
    return design_lti_lqg(model, omega)


def _direct_lab_response(model, omega, p, q, axis, n_steps=4000):
    """Fourier coefficients of the periodic steady response of the lab-frame linear system.

    Independent of the rotating-frame shortcut: the lab-frame Jacobian A(t) (period pi/Omega,
    from the lab dynamics) with a force tone F0 cos(w0 t), w0 = 2 Omega p / q, written as an
    exosystem (c, s); the monodromy over the common period q pi / Omega (Magnus-6) gives the
    periodic initial state, and a uniform sampling of one period gives the exact harmonics.
    """
    system = lab_frame_system(model, omega, frame="lab")
    rate = system.rate_scale_rad_s
    scale = np.array([1.0] * 3 + [rate] * 3)
    w0 = 2 * omega * p / q
    period = q * math.pi / omega
    h = period / n_steps
    accel = rate**2  # force / mass of the tone: a response of order 1 m
    t_nodes = magnus6_nodes(np.arange(n_steps) * h, h)
    a_lab = system.A(t_nodes) * (scale[None, :] / scale[:, None])  # scaled state [r, v / rate]
    aug = np.zeros((*a_lab.shape[:-2], 8, 8))
    aug[..., :6, :6] = a_lab
    aug[..., 3 + axis, 6] = accel / rate
    aug[..., 6, 7], aug[..., 7, 6] = -w0, w0
    steps = magnus6_step(aug, h)
    phi = np.eye(8)
    for step in steps:
        phi = step @ phi
    x0 = np.linalg.solve(np.eye(6) - phi[:6, :6], phi[:6, 6])
    state = np.concatenate([x0, [1.0, 0.0]])
    samples = np.empty((n_steps, 3))
    for k, step in enumerate(steps):
        samples[k] = state[:3]
        state = step @ state
    assert np.allclose(state[:6], np.concatenate([x0]), rtol=0, atol=1e-9 * np.max(np.abs(x0)))
    coeff = 2 * np.fft.fft(samples, axis=0) / n_steps  # bin j: frequency j / period
    force = model.mass_kg * accel
    return coeff / force, p, q  # bin p: w0; bin p + q: w0 + 2 Omega; bin q - p: 2 Omega - w0


@pytest.mark.parametrize("axis", [0, 2])
def test_lab_response_matches_direct_periodic_integration(uhv, axis):
    model, omega = uhv
    p, q = (2, 11) if axis == 0 else (1, 14)  # f0 = 152.9 kHz (x, near two lines), 60.1 kHz (z)
    coeff, p, q = _direct_lab_response(model, omega, p, q, axis)
    f0 = omega / math.pi * p / q
    a, b = model.rotating_frame_matrices(omega)
    response = lab_harmonic_response(a, b, POSITIONS, omega_rad_s=omega,
                                     frequency_hz=[f0, f0 + omega / math.pi, f0 - omega / math.pi])
    k = {h: response.harmonics.index(h) for h in (-2, 0, 2)}
    h0 = response.gain[0, k[0], :, axis]
    assert np.max(np.abs(coeff[p] - h0)) < 1e-9 * np.max(np.abs(h0))
    if axis == 0:  # sidebands at w0 + 2 Omega and at 2 Omega - w0 (conjugate of a negative one)
        upper = response.gain[1, k[2], :, axis]
        lower = response.gain[2, k[-2], :, axis].conj()
        assert np.max(np.abs(coeff[p + q] - upper)) < 1e-9 * np.max(np.abs(h0))
        assert np.max(np.abs(coeff[q - p] - lower)) < 1e-9 * np.max(np.abs(h0))
        assert abs(upper[0]) > 1e-3 * abs(h0[0])  # the sidebands are really there
    # nothing else: the response holds only w0 and w0 +- 2 Omega
    rest = np.delete(np.abs(coeff[: coeff.shape[0] // 2]), [p, p + q, q - p], axis=0)
    assert np.max(rest) < 1e-9 * np.max(np.abs(h0))


def test_eigen_and_solve_evaluations_of_the_response_agree():
    """The harmonic gains by the eigendecomposition of A (well-conditioned eigenvectors) equal one
    solve per frequency, and a defective A (critically damped axes: a Jordan block, infinite
    eigenvector condition number) is evaluated by the solves: against the sum over the circular
    parts written out here, T_k = sum_{s_a + s_b = k} M_a C (i (w - s_a Omega) - A)^-1 B N_b."""
    plus = 0.5 * np.array([[1.0, 1j, 0.0], [-1j, 1.0, 0.0], [0.0, 0.0, 0.0]])
    zero = np.diag([0.0, 0.0, 1.0])
    outputs, inputs = ((plus, 1), (plus.conj(), -1), (zero, 0)), ((plus.conj(), 1), (plus, -1), (zero, 0))
    omega, freqs = 2 * np.pi * 3e5, np.linspace(1e4, 1.5e6, 37)
    rng = np.random.default_rng(27)
    stiff = np.diag([2.1, 0.7, 1.3]) * (2 * np.pi * 2e5) ** 2
    coupling = np.array([[0.0, 2.0, 0.0], [-2.0, 0.0, 0.0], [0.0, 0.0, 0.0]]) * omega  # Coriolis
    b = np.vstack([np.zeros((3, 3)), rng.normal(size=(3, 3))])
    for damping in (np.full(3, 2 * np.pi * 1e4), 2 * np.sqrt(np.diag(stiff))):  # generic / critical
        a = np.block([[np.zeros((3, 3)), np.eye(3)],
                      [-stiff, -(np.diag(damping) if damping[0] > 1e5 else np.diag(damping) + coupling)]])
        got = lab_harmonic_response(a, b, POSITIONS, omega_rad_s=omega, frequency_hz=freqs).gain
        want = np.zeros_like(got)
        for m_out, s_a in outputs:
            for n_in, s_b in inputs:
                for i, w in enumerate(2 * np.pi * freqs):
                    g = POSITIONS @ np.linalg.solve(1j * (w - s_a * omega) * np.eye(6) - a, b)
                    want[i, s_a + s_b + 2] += m_out @ g @ n_in
        assert np.max(np.abs(got - want)) < 1e-10 * np.max(np.abs(want))


def test_h0_in_circular_components(uhv):
    """H_0,xx = H_0,yy = [g+(w - Omega) + g+(-w - Omega)^*] / 2, H_0,zz = G'_zz(w)."""
    model, omega = uhv
    a, b = model.rotating_frame_matrices(omega)
    f = np.array([3e4, 1.5e5, 7e5])
    h0 = lab_harmonic_response(a, b, POSITIONS, omega_rad_s=omega, frequency_hz=f).direct

    def g_rot(w):
        return np.array([POSITIONS @ np.linalg.solve(1j * x * np.eye(6) - a, b) for x in w])

    def g_plus(w):
        g = g_rot(w)
        return 0.5 * (g[:, 0, 0] + g[:, 1, 1] + 1j * (g[:, 1, 0] - g[:, 0, 1]))

    w = 2 * np.pi * f
    expected = 0.5 * (g_plus(w - omega) + g_plus(-w - omega).conj())
    np.testing.assert_allclose(h0[:, 0, 0], expected, rtol=1e-9)
    np.testing.assert_allclose(h0[:, 1, 1], expected, rtol=1e-9)
    np.testing.assert_allclose(h0[:, 2, 2], g_rot(w)[:, 2, 2], rtol=1e-9)


def test_time_averaged_psd_reduces_to_rotating_shortcut_for_isotropic_noise(uhv):
    model, omega = uhv
    a, b = model.rotating_frame_matrices(omega)
    f = np.geomspace(1e4, 2e6, 40)
    two_sided = np.array([3.0, 3.0, 5.0]) * 1e-40
    mine = lab_harmonic_response(a, b, POSITIONS, omega_rad_s=omega,
                                 frequency_hz=f).time_averaged_psd(2 * two_sided)
    # independent reference, the rotating-frame shortcut for isotropic transverse noise (the
    # replaced App. D of the paper): zeta = x + i y = e^{i Omega t} zeta', and the time-averaged
    # S_xx(w) = [S_zeta'(w - Omega) + S_zeta'(-w - Omega)] / 4, z unchanged (two-sided -> x2)
    def spectra(w):
        h = np.linalg.solve(1j * w[:, None, None] * np.eye(6) - a, np.broadcast_to(b, (w.size, 6, 3)))[:, :3]
        return h @ np.diag(two_sided) @ np.conj(np.swapaxes(h, 1, 2))

    def zeta(s):
        return (s[:, 0, 0] + s[:, 1, 1] + 1j * (s[:, 1, 0] - s[:, 0, 1])).real

    w = 2 * np.pi * f
    s_xx = 2 * 0.25 * (zeta(spectra(w - omega)) + zeta(spectra(-w - omega)))
    s_zz = 2 * spectra(w)[:, 2, 2].real
    for i, ref in enumerate((s_xx, s_xx, s_zz)):
        np.testing.assert_allclose(mine[:, i], ref, rtol=1e-9)
    # the simulator's analysis function is the same computation
    via = lab_psd_from_rotating(a, b, two_sided, omega, f)
    np.testing.assert_allclose(via["x"], mine[:, 0], rtol=1e-12)


def test_time_averaged_psd_integrates_to_the_periodic_lyapunov_variance():
    """Anisotropic lab noise (like the recoil): the PSD integral is the turn-averaged lab variance.

    Independent route: in the rotating frame the lab white noise diag(S) has the periodic
    intensity B R^T S R B^T = Q0 + Q2 e^{2 i Omega t} + c.c.; its periodic covariance
    P0 + P2 e^{2 i Omega t} + c.c. solves A P0 + P0 A' + Q0 = 0 and
    (A - 2 i Omega) P2 + P2 A' + Q2 = 0, and the lab x variance averaged over a turn follows.
    """
    model = load_model(MODELS / "paper_feedback.yaml", {"gas.pressure": "10 mbar"})
    omega = 1.5 * model.omega_c_closed_form()
    a, b = model.rotating_frame_matrices(omega)
    s = np.array([1.0, 3.0, 2.0])  # one-sided [N^2/Hz]
    m_plus = 0.5 * np.array([[1, 1j, 0], [-1j, 1, 0], [0, 0, 0]])
    m_minus = m_plus.conj()
    p0_ = np.diag([0.0, 0.0, 1.0])
    # R^T S R = sum over (e^{i th} M- + e^{-i th} M+ + P0) S (e^{i th} M+ ... )^T, two-sided S/2
    parts = {1: m_minus, -1: m_plus, 0: p0_}
    q = {0: np.zeros((3, 3), complex), 2: np.zeros((3, 3), complex)}
    for sa, ma in parts.items():
        for sb, mb in parts.items():
            if sa + sb in q:
                q[sa + sb] += ma @ np.diag(s / 2) @ mb.T
    # solved as Kronecker systems in the scaled state [r, v / omega] (SI spans 1e-34..1e35)
    d = np.array([1.0] * 3 + [omega] * 3)
    a_s = a / d[:, None] * d[None, :]
    qs = {k: (b @ v @ b.T) / np.outer(d, d) for k, v in q.items()}

    def sylvester(shift):
        lhs = np.kron(np.eye(6), a_s - shift * np.eye(6)) + np.kron(a_s, np.eye(6))
        x = np.linalg.solve(lhs, -qs[0 if shift == 0 else 2].reshape(-1, order="F"))
        return x.reshape(6, 6, order="F") * np.outer(d, d)

    p0, p2 = sylvester(0).real, sylvester(2j * omega)
    # lab x = e_x R r': R = e^{i th} M+ + e^{-i th} M- + P0; time-averaged <x^2>
    rows = {1: np.eye(3)[0] @ m_plus, -1: np.eye(3)[0] @ m_minus}
    pr0, pr2 = p0[:3, :3], p2[:3, :3]
    var = 0.0
    for sa, ra in rows.items():
        for sb, rb in rows.items():
            k = -(sa + sb)  # the covariance harmonic that makes the product time independent
            block = pr0 if k == 0 else (pr2 if k == 2 else pr2.conj())
            var += ra @ block @ rb
    f = np.linspace(1.0, 3e6, 100001)
    psd = lab_harmonic_response(a, b, POSITIONS, omega_rad_s=omega,
                                frequency_hz=f).time_averaged_psd(s)[:, 0]
    integral = trapezoid(psd, f)
    assert integral == pytest.approx(var.real, rel=2e-3)
    assert abs(var.imag) < 1e-9 * abs(var.real)


def test_noise_sources_split_the_recoil_by_detection_efficiency(uhv):
    model, _ = uhv
    src = force_noise_sources(model)
    np.testing.assert_allclose(src.thermal_N2_per_hz, 4 * model.mass_kg * model.damping_rate_per_s
                               * sc.k * model.temperature_K, rtol=1e-12)
    np.testing.assert_allclose(src.recoil_N2_per_hz + src.backaction_N2_per_hz,
                               2 * model.recoil_force_psd_two_sided, rtol=1e-12)
    # the detected light's backaction and the imprecision are a Heisenberg pair (one-sided hbar^2)
    np.testing.assert_allclose(src.backaction_N2_per_hz * src.imprecision_m2_per_hz, sc.hbar**2,
                               rtol=1e-12)
    np.testing.assert_allclose(src.detection_efficiency, [0.01, 0.01, 0.001])


def test_zepto_newton_figures_and_in_loop_invariance_of_the_decoupled_axis(uhv, uhv_design):
    model, omega = uhv
    free = minimum_force_noise(model, omega)
    fb = minimum_force_noise(model, omega, design=uhv_design)
    assert np.all((free.total_asd_N_per_sqrt_hz > 1e-21) & (free.total_asd_N_per_sqrt_hz < 1e-19))
    assert np.all((fb.total_asd_N_per_sqrt_hz > 1e-21) & (fb.total_asd_N_per_sqrt_hz < 1e-19))
    # never below the white force input along the axis (its k = 0, j = i term alone gives it)
    src = force_noise_sources(model)
    for result in (free, fb):
        assert np.all(result.total_asd_N_per_sqrt_hz**2 >= (1 - 1e-9) * src.force_N2_per_hz)
    # z is decoupled: an in-loop measurement refers to force exactly as without feedback
    f = np.geomspace(1e3, 2e6, 200)
    a = force_sensitivity(model, omega, f)
    c = force_sensitivity(model, omega, f, design=uhv_design)
    np.testing.assert_allclose(c.total_N2_per_hz[:, 2], a.total_N2_per_hz[:, 2], rtol=1e-6)
    assert not np.allclose(c.response_m_per_N[:, 2], a.response_m_per_N[:, 2], rtol=1e-2)
    # far from the lines along x the imprecision dominates: S_imp / |H_0|^2
    k = np.argmin(np.abs(f - 1e4))
    assert a.contributions_N2_per_hz[3, k, 0] == pytest.approx(
        src.imprecision_m2_per_hz[0] / abs(a.response_m_per_N[k, 0]) ** 2, rel=1e-12)


def test_tone_steady_state_solves_the_driven_rotating_dynamics(uhv):
    """d/dt x_ss = A x_ss + B R(Omega t)^T F0 cos(w0 t) (central differences)."""
    model, omega = uhv
    a, b = model.rotating_frame_matrices(omega)
    f0, force = 1.2e5, np.array([1e-15, 2e-16, 5e-16])
    w0 = 2 * np.pi * f0

    def state(t):
        return tone_steady_state(a, b, omega_rad_s=omega, frequency_hz=f0, force_N=force,
                                 time_s=t)

    t, dt = 3.3e-6, 1e-10
    rate = (state(t + dt) - state(t - dt)) / (2 * dt)
    expected = a @ state(t) + b @ (rotation(omega * t).T @ force) * np.cos(w0 * t)
    for block in (slice(0, 3), slice(3, 6)):
        scale = np.max(np.abs(expected[block]))
        assert np.max(np.abs(rate[block] - expected[block])) < 1e-6 * scale


def test_lockin_prediction_for_a_flat_spectrum_is_the_enbw_formula():
    h, n = 2e-8, 5000
    exact, flat = lockin_noise_variance(lambda f: np.full(np.shape(f), 3e-27), 1.5e5,
                                        sample_dt_s=h, n_samples=n)
    assert exact == pytest.approx(flat, rel=1e-9)
    assert flat == pytest.approx(2 * 3e-27 * 1.5 / (n * h), rel=1e-6)


def test_lockin_statistics_of_gaussian_samples():
    rng = np.random.default_rng(5)
    n, sigma2, expected = 20000, 2.0, 3.0 + 4.0j
    z = expected + np.sqrt(sigma2 / 2) * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
    s = lockin_statistics(z, expected, sigma2)
    assert abs(s.amplitude_ratio - 1) < 4 * s.amplitude_ratio_sigma
    assert abs(s.noise_ratio - 1) < 4 * s.noise_ratio_sigma
    assert abs(s.snr_ratio - 1) < 4 * s.snr_ratio_sigma
    assert s.amplitude_ratio_sigma == pytest.approx(np.sqrt(sigma2 / (2 * n)) / abs(expected),
                                                    rel=0.05)
    with pytest.raises(SolverError, match="fewer than two finite outputs"):
        lockin_statistics([np.nan, 1.0], expected, sigma2)


def test_tone_is_recovered_with_feedback_on_the_linear_plant(uhv, uhv_design):
    """Statistical check (fixed seed, 4 sigma): amplitude, noise and SNR of a tone near the minimum."""
    model, omega = uhv
    params = ForceSensitivityParams(n_particles=8, n_segments=2, segment_s=0.25e-3,
                                    discard_s=0.05e-3)
    f0 = float(minimum_force_noise(model, omega, design=uhv_design).frequency_hz[0])
    h = 2e-8
    n_seg = round(params.segment_s / h)

    def psd(f):
        return force_sensitivity(model, omega, np.atleast_1d(f),
                                 design=uhv_design).measured_total_psd_m2_per_hz[:, 0]

    variance, _ = lockin_noise_variance(psd, f0, sample_dt_s=h, n_samples=n_seg)
    h0 = complex(force_sensitivity(model, omega, [f0], design=uhv_design).response_m_per_N[0, 0])
    force = np.sqrt(100.0 * variance) / abs(h0)
    z, survived, _, _ = run_tone_check(model, omega, uhv_design, "feedback", "linear", f0, force,
                                   params, 2024)
    s = lockin_statistics(z, h0 * force, variance)
    assert survived == 1.0
    assert abs(s.amplitude_ratio - 1) < 4 * s.amplitude_ratio_sigma
    assert abs(s.noise_ratio - 1) < 4 * s.noise_ratio_sigma
    # the sampled loop lags the continuous model by ~1.5 samples: a few 1e-2 rad at 50 MHz
    assert abs(s.phase_error_rad) < 0.08


def test_errors_name_what_is_wrong(uhv, uhv_design):
    model, omega = uhv
    with pytest.raises(ConfigError, match="design: made for Omega"):
        force_sensitivity(model, 1.1 * omega, [1e5], design=uhv_design)
    with pytest.raises(SolverError, match="free rotating-frame dynamics grows"):
        force_sensitivity(model, 0.5 * omega / 1.5, [1e5])
    with pytest.raises(ConfigError, match="frequency_hz: expected finite frequencies > 0"):
        force_sensitivity(model, omega, [0.0, 1e5])
    with pytest.raises(ConfigError, match="frequency_range_hz"):
        minimum_force_noise(model, omega, frequency_range_hz=(1e5, 1e3))
    setup = {"detection": {"efficiency": {"x": 0.01, "y": 0.01, "z": 0.001}}}
    with pytest.raises(ConfigError, match=r"params\.free_detuning_hz"):
        check(ForceSensitivityParams(free_detuning_hz=100.0), setup)
    with pytest.raises(ConfigError, match=r"params\.check_plants\.1: got 'fast'"):  # the schema's
        validate(ForceSensitivityParams, {"check_plants": ["linear", "fast"]}, prefix="params.")
    with pytest.raises(ConfigError, match=r"params\.dt_s"):
        check(ForceSensitivityParams(dt_s=1e-7), setup)
    with pytest.raises(ConfigError, match="detection"):
        check(ForceSensitivityParams(), {"detection": None})
