"""Technical noise on the linearised trap (saddlectl.stability.noise_response): exact white results,
the second-order coloured results, and their agreement with independent closed forms."""

import math

import numpy as np
import pytest
from testkit import MODELS

from saddlectl import load_model
from saddlectl.errors import ConfigError
from saddlectl.quantum.normal_modes import normal_modes
from saddlectl.stability import coloured_noise as cn
from saddlectl.stability import noise_model as nm
from saddlectl.stability import noise_response as nr


@pytest.fixture(scope="module")
def table1():
    model = load_model(MODELS / "paper_table1.yaml")
    return model, 1.5 * model.omega_c_closed_form()


@pytest.fixture(scope="module")
def low_pressure():
    """Table I at 1e-5 mbar without recoil: damping 1e-6 of the mode frequencies."""
    model = load_model(MODELS / "paper_feedback.yaml", overrides={"forces.photon_recoil": False})
    return model, 1.5 * model.omega_c_closed_form()


def test_issue_estimate_of_rin_on_table1(table1):
    """The independent estimate of issue 14 (linear plant, 10 mbar, 1.5 Omega_c): <x^2> +4 % at
    1e-9 /Hz, +67 % at 1e-8 /Hz, the axial variance changes by < 3 %, the MS limit near 2.5e-8."""
    model, omega = table1
    base = nr.white_response(model, omega, nm.NoiseLevels())
    ratios = [nr.white_response(model, omega, nm.NoiseLevels(relative_intensity=s)).position_variance_m2
              / base.position_variance_m2 - 1 for s in (1e-9, 1e-8)]
    assert ratios[0][0] == pytest.approx(0.04, abs=0.005)
    assert ratios[1][0] == pytest.approx(0.67, abs=0.02)
    assert ratios[1][2] < 0.03
    assert nr.ms_stability_limit(model, omega) == pytest.approx(2.5e-8, rel=0.03)


@pytest.mark.parametrize("source", nm.SOURCES)
def test_coloured_method_with_a_white_spectrum_is_the_exact_white_result(table1, source):
    """Two code paths (lab-frame periodic Lyapunov / rotating-frame cumulant in the eigenbasis).

    They differ only by the spectrum's cut below 1 Hz and above 1 GHz (phase: 100 MHz), whose
    share of the kernel is below 1e-4 for these lines (damping 5.5e4 /s, frequencies 1e5-1e6 rad/s).
    """
    model, omega = table1
    level = {"relative_intensity": 1e-8, "rotation_phase": 1e-10, "pointing": 1e-22}[source]
    f_high = 1e8 if source == "rotation_phase" else 1e9
    levels = nm.NoiseLevels.only(source, level)
    if source == "rotation_phase":  # the band's phase variance, 0.01 rad^2, enters both alike
        levels = nm.NoiseLevels(rotation_phase=level, phase_variance_rad2=level * (f_high - 1.0))
    exact = nr.white_response(model, omega, levels)
    spectra = ({"pointing_x": level, "pointing_y": level} if source == "pointing"
               else {source: level})
    coloured = cn.coloured_response(model, omega, spectra, f_high_hz=f_high)
    np.testing.assert_allclose(coloured.position_variance_m2, exact.position_variance_m2, rtol=1e-4)
    np.testing.assert_allclose(coloured.occupations, exact.occupations, rtol=1e-4)
    rates = exact.heating_rates_quanta_per_s[source]
    # a mode the source does not reach (axial, for phase and pointing) gets rounding only
    np.testing.assert_allclose(coloured.heating_rates_quanta_per_s[source], rates, rtol=1e-4,
                               atol=1e-12 * np.max(rates))


def test_axial_parametric_heating_is_the_oscillator_closed_form(low_pressure):
    """Savard et al., PRA 56, R1095 (1997): dE/dt = pi^2 nu^2 S(2 nu) E for RIN of one-sided PSD S.

    The axial mode is a plain oscillator; damping (1e-6 of nu) corrects at O(gamma/nu).
    """
    model, omega = low_pressure
    s = 1e-10
    r = nr.white_response(model, omega, nm.NoiseLevels(relative_intensity=s))
    nu = r.modes.frequencies_hz[2]
    expected = math.pi**2 * nu**2 * s * (r.reference_occupations[2] + 0.5)
    assert r.heating_rates_quanta_per_s["relative_intensity"][2] == pytest.approx(expected, rel=1e-5)
    # the kernel puts it in the band around 2 nu_z (and its total is the white rate)
    edges = np.geomspace(1e3, 1e8, 501)
    kernel = cn.heating_kernel(model, omega, source="relative_intensity", edges_hz=edges)
    assert s * kernel.sum(axis=0)[2] == pytest.approx(expected, rel=1e-4)
    band = np.searchsorted(edges, 2 * nu) - 1
    assert kernel[band, 2] / kernel[:, 2].sum() > 0.999


def test_single_pointing_axis_heats_half_as_much_as_two(table1):
    """A lab-fixed axis seen from the rotating frame averages to half the isotropic injection."""
    model, omega = table1
    both = nr.white_response(model, omega, nm.NoiseLevels(pointing=(1e-22, 1e-22)))
    one = nr.white_response(model, omega, nm.NoiseLevels(pointing=(1e-22, 0.0)))
    np.testing.assert_allclose(one.heating_rates_quanta_per_s["pointing"],
                               0.5 * both.heating_rates_quanta_per_s["pointing"], rtol=1e-9)


def test_heating_is_linear_in_the_level_and_multiplicative_noise_scales_with_the_state(table1):
    model, omega = table1
    r1 = nr.white_response(model, omega, nm.NoiseLevels(relative_intensity=1e-9))
    r2 = nr.white_response(model, omega, nm.NoiseLevels(relative_intensity=2e-9))
    np.testing.assert_allclose(r2.heating_rates_quanta_per_s["relative_intensity"],
                               2 * r1.heating_rates_quanta_per_s["relative_intensity"], rtol=1e-12)
    cold = np.diag(np.diag(r1.covariance_rotating) / 10.0)
    r3 = nr.white_response(model, omega, nm.NoiseLevels(relative_intensity=1e-9),
                           reference_covariance=cold)
    assert np.all(r3.heating_rates_quanta_per_s["relative_intensity"]
                  < 0.2 * r1.heating_rates_quanta_per_s["relative_intensity"])


def test_coloured_spectrum_only_acts_at_the_transition_frequencies(low_pressure):
    """RIN confined to a band that holds no sum or difference of mode frequencies does not heat."""
    model, omega = low_pressure
    nu = normal_modes(model, omega).frequencies_hz
    lines = np.concatenate([nu[:, None] + nu[None, :], np.abs(nu[:, None] - nu[None, :])]).ravel()
    f0 = 0.5 * (2 * nu[2] + np.min(lines[lines > 2 * nu[2] * 1.05]))
    band = (f0 * 0.99, f0 * 1.01)
    assert not np.any((lines > band[0]) & (lines < band[1]))

    def spectrum(f):
        return np.where((f > band[0]) & (f < band[1]), 1e-8, 0.0)

    r = cn.coloured_response(model, omega, {"relative_intensity": spectrum})
    white = nr.white_response(model, omega, nm.NoiseLevels(relative_intensity=1e-8))
    assert np.all(r.heating_rates_quanta_per_s["relative_intensity"]
                  < 1e-6 * white.heating_rates_quanta_per_s["relative_intensity"])


def test_white_response_takes_ellipticity_and_modulation():
    """Exact for any setup the lab-frame model knows; the coloured method refuses them."""
    base = load_model(MODELS / "paper_table1.yaml")
    omega = 1.5 * base.omega_c_closed_form()
    ideal = nr.white_response(base, omega, nm.NoiseLevels(relative_intensity=1e-9))
    for overrides in ({"beam.ellipticity": 0.02},
                      {"modulation.power_depth": 0.05, "modulation.power_frequency": omega / math.pi}):
        model = load_model(MODELS / "paper_table1.yaml", overrides=overrides)
        r = nr.white_response(model, omega, nm.NoiseLevels(relative_intensity=1e-9))
        assert r.ms_stable
        np.testing.assert_allclose(r.position_variance_m2, ideal.position_variance_m2, rtol=0.2)
        assert not np.allclose(r.position_variance_m2, ideal.position_variance_m2, rtol=1e-3, atol=0)
        with pytest.raises(ConfigError, match="ideal rotating saddle"):
            cn.coloured_response(model, omega, {"relative_intensity": 1e-9})


def test_bad_input(table1):
    model, omega = table1
    with pytest.raises(ConfigError, match="omega_rad_s"):
        nr.white_response(model, -1.0, nm.NoiseLevels())
    with pytest.raises(ConfigError, match="does not trap"):
        nr.white_response(model, 0.5 * model.omega_c_closed_form(), nm.NoiseLevels())
    with pytest.raises(ConfigError, match="noise levels"):
        nm.NoiseLevels(relative_intensity=-1.0)
    with pytest.raises(ConfigError, match="source"):
        nr.ms_stability_limit(model, omega, source="pointing")
    with pytest.raises(ConfigError, match="channel"):
        cn.coloured_response(model, omega, {"rin": 1e-9})


def test_band_limits_of_a_white_spectrum_are_the_exact_white_limit(table1):
    """Rotating-frame cumulant eigenvalue problem against the lab-frame monodromy bisection."""
    model, omega = table1
    for source in nm.MULTIPLICATIVE:
        exact = nr.ms_stability_limit(model, omega, source=source, rtol=1e-8)
        whole = cn.band_ms_stability_limits(model, omega, np.array([1.0, 1e9]), source=source)[0]
        assert whole == pytest.approx(exact, rel=1e-4)


def test_heating_rate_is_the_initial_slope_of_the_occupations(low_pressure):
    """The rate of white_response against the transient of second_moments (same equation, other use).

    Multiplicative noise makes n(t) grow as n0 (1 + Gamma t + ...): the secant slope over t is
    rate (1 + Gamma t / 2 + ...), so the Richardson combination 2 s(t) - s(2 t) of 10 and 20 drive
    periods recovers the initial rate up to O((Gamma t)^2) ~ 1e-6 (Gamma ~ 400 /s, t = 12 us).
    """
    from saddlectl.frames import inverse_frame_transform

    model, omega = low_pressure
    levels = nm.NoiseLevels(relative_intensity=1e-10, rotation_phase=1e-10, pointing=(1e-24, 1e-24))
    r = nr.white_response(model, omega, levels)
    start = nr.white_response(model, omega, nm.NoiseLevels()).covariance_lab_t0

    def secant(t):
        moments = nr.second_moments(model, omega, levels, start, [0.0, t])
        quiet = nr.second_moments(model, omega, nm.NoiseLevels(), start, [0.0, t])
        tinv = inverse_frame_transform(np.array([0.0, omega * t]), omega)
        n = r.modes.occupations(tinv @ moments @ np.swapaxes(tinv, 1, 2))
        n0 = r.modes.occupations(tinv @ quiet @ np.swapaxes(tinv, 1, 2))
        return ((n[1] - n0[1]) - (n[0] - n0[0])) / t

    t = 10 * math.pi / omega
    slope = 2 * secant(t) - secant(2 * t)
    np.testing.assert_allclose(slope, sum(r.heating_rates_quanta_per_s.values()), rtol=1e-4)


def test_closed_loop_response():
    """Without noise it is the design's Lyapunov covariance; with the loop opened (K = L = 0) the
    plant block is the rotating-frame open-loop result of the cumulant path (another code path:
    6-dim eigenbasis against the 12-dim Kronecker system); RIN heats the cooled modes."""
    import dataclasses

    from saddlectl.control.lqg import design_lti_lqg

    model = load_model(MODELS / "paper_feedback.yaml")
    omega = 1.5 * model.omega_c_closed_form()
    design = design_lti_lqg(model, omega, input_weight=100.0)
    quiet = nr.closed_loop_response(model, design, nm.NoiseLevels())
    np.testing.assert_allclose(quiet.covariance, design.closed_loop_covariance(), rtol=1e-9,
                               atol=1e-9 * np.max(np.abs(quiet.covariance)))
    noisy = nr.closed_loop_response(model, design, nm.NoiseLevels(relative_intensity=1e-8))
    assert noisy.ms_stable and np.all(noisy.occupations[:2] > 1.1 * quiet.occupations[:2])
    opened = dataclasses.replace(design, K=np.zeros_like(design.K), L=np.zeros_like(design.L))
    level = 1e-14  # below the open loop's MS limit at 1e-5 mbar (2.5e-14 /Hz)
    loop = nr.closed_loop_response(model, opened, nm.NoiseLevels(relative_intensity=level))
    direct = cn.coloured_response(model, omega, {"relative_intensity": level})
    np.testing.assert_allclose(np.diag(loop.plant_covariance), np.diag(direct.covariance_rotating),
                               rtol=1e-6)
