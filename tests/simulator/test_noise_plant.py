"""Technical noise on the plant: the simulator against the linear predictions (issue 14, item 3).

Table I at 1.5 Omega_c. Statistics: each particle is one independent experiment (its own noise
realisation, seeded); a quantity is averaged over particles and its sigma is the particles' spread
/ sqrt(N). Assertions are at 4 sigma (a false alarm per assertion of 6e-5 for Gaussian errors).
"""

import math

import numpy as np
import pytest
from testkit import MODELS

from saddlectl import load_model
from saddlectl.frames import inverse_frame_transform
from saddlectl.physics.technical_noise import Spectrum, TechnicalNoise
from saddlectl.quantum.normal_modes import normal_modes
from saddlectl.simulator.core import simulate
from saddlectl.stability import coloured_noise as cn
from saddlectl.stability import noise_model as nm
from saddlectl.stability import noise_response as nr

UNITS = {"relative_intensity": "1/Hz", "rotation_phase": "rad^2/Hz", "pointing": "m^2/Hz"}
N_SIGMA = 4.0


def _noise(source: str, spectrum: Spectrum) -> TechnicalNoise:
    if source == "pointing":
        return TechnicalNoise(spectra={"pointing_x": spectrum, "pointing_y": spectrum})
    return TechnicalNoise(spectra={source: spectrum})


def _start(model, covariance, n, seed):
    rng = np.random.default_rng(seed)
    return model.equilibrium_state + rng.multivariate_normal(np.zeros(6), covariance, size=n,
                                                             method="eigh")


@pytest.fixture(scope="module")
def table1():
    model = load_model(MODELS / "paper_table1.yaml")
    return model, 1.5 * model.omega_c_closed_form()


def _stationary_check(model, omega, noise, predicted, start_covariance, *, plant="linear", n=300,
                      settle=2e-5, sample=2e-4, seed=1):
    """Per-particle time averages of (r_i - r_eq)^2 after ``settle``: ratio to the prediction, sigma."""
    ds = simulate(model, omega=omega, duration_s=settle + sample, dt_s=10e-9, n_particles=n,
                  seed=seed, plant=plant, save_every=500,
                  initial=_start(model, start_covariance, n, seed + 100), technical_noise=noise)
    late = ds["time"].values >= settle
    x = ds["position"].values[late] - model.equilibrium_state[:3]
    per_particle = np.mean(x**2, axis=0)
    assert np.all(np.isfinite(per_particle))
    mean = per_particle.mean(axis=0)
    sigma = per_particle.std(axis=0, ddof=1) / math.sqrt(n)
    return mean / predicted, sigma / predicted


@pytest.mark.parametrize("source,fraction", [("relative_intensity", 0.6), ("pointing", 2.0)])
def test_stationary_variance_with_white_noise(table1, source, fraction):
    """White noise, linear plant, 10 mbar: <x^2>, <y^2>, <z^2> against the exact periodic Lyapunov
    prediction. RIN at 0.6 of the mean-square limit (<x^2> x 2.2), pointing at twice the level that
    doubles <x^2>. (White phase noise up to the simulator's 1/(2 dt) has a dt-dependent variance
    S / (2 dt); see the band-limited test below.)"""
    model, omega = table1
    base = nr.white_response(model, omega, nm.NoiseLevels())
    if source == "pointing":
        unit = nr.white_response(model, omega, nm.NoiseLevels.only("pointing", 1e-24))
        level = fraction * 1e-24 * base.position_variance_m2[0] / (
            unit.position_variance_m2[0] - base.position_variance_m2[0])
    else:
        level = fraction * nr.ms_stability_limit(model, omega, source=source)
    response = nr.white_response(model, omega, nm.NoiseLevels.only(source, level))
    assert response.position_variance_m2[0] > 1.8 * base.position_variance_m2[0]
    ratio, sigma = _stationary_check(model, omega, _noise(source, Spectrum(unit=UNITS[source], level=level)),
                                     response.position_variance_m2, response.covariance_lab_t0)
    assert np.all(np.abs(ratio - 1) < N_SIGMA * sigma), (ratio, sigma)
    assert np.all(sigma < 0.05)


def test_stationary_variance_with_band_limited_white_phase_noise(table1):
    """Phase noise flat up to 3 MHz (above every transition frequency, 1.2 MHz at most) at 0.6 of
    the white MS limit: variance sigma^2 = 0.018 rad^2 over the band, which weakens the saddle's
    harmonic by exp(-2 sigma^2) = 0.965 (in the prediction); the fluctuations are first order in
    phi, with corrections of order (2 sigma)^2 = 7 % of the phase-noise part (below 4 sigma here)."""
    model, omega = table1
    level = 0.6 * nr.ms_stability_limit(model, omega, source="rotation_phase")
    spectrum = Spectrum(unit="rad^2/Hz", level=level, band_hz=(1e3, 3e6))
    response = cn.coloured_response(model, omega, {"rotation_phase": spectrum})
    base = nr.white_response(model, omega, nm.NoiseLevels())
    assert response.position_variance_m2[0] > 1.6 * base.position_variance_m2[0]
    ratio, sigma = _stationary_check(model, omega, _noise("rotation_phase", spectrum),
                                     response.position_variance_m2, response.covariance_lab_t0, seed=5)
    assert np.all(np.abs(ratio - 1) < N_SIGMA * sigma), (ratio, sigma)


def test_stationary_variance_with_white_rin_on_the_full_plant(table1):
    """The same on the nonlinear plant: the thermal amplitude (~15 nm) is 4 % of the waist, so
    the optical nonlinearity changes the variances by ~0.1 %, far below sigma."""
    model, omega = table1
    level = 0.6 * nr.ms_stability_limit(model, omega)
    response = nr.white_response(model, omega, nm.NoiseLevels(relative_intensity=level))
    noise = _noise("relative_intensity", Spectrum(unit="1/Hz", level=level))
    ratio, sigma = _stationary_check(model, omega, noise, response.position_variance_m2,
                                     response.covariance_lab_t0, plant="full", seed=7)
    assert np.all(np.abs(ratio - 1) < N_SIGMA * sigma), (ratio, sigma)


def test_stationary_variance_with_coloured_rin(table1):
    """A coloured spectrum, S(f) = S0 300 kHz / f above 10 kHz (0 below, so that the slow part the
    run cannot draw is absent from both), against the second-order (cumulant) prediction; S0 is 0.8
    of the white MS limit, so the spectrum at the parametric lines (2 nu = 0.52 and 1.15 MHz) is
    0.46 and 0.21 of it. The drawn process matches the spectrum to 0.6 % up to 1.5 MHz."""
    model, omega = table1
    s0 = 0.8 * nr.ms_stability_limit(model, omega)
    spectrum = Spectrum(unit="1/Hz", level=s0, exponent=-1.0, reference_frequency_hz=3e5,
                        band_hz=(1e4, 1e9))
    assert TechnicalNoise(spectra={"relative_intensity": spectrum}).discretization_errors(
        dt_s=10e-9, duration_s=2.2e-4, f_max_hz=1.5e6)["relative_intensity"] < 0.01
    response = cn.coloured_response(model, omega, {"relative_intensity": spectrum})
    base = nr.white_response(model, omega, nm.NoiseLevels())
    assert response.ms_stable and response.position_variance_m2[0] > 1.3 * base.position_variance_m2[0]
    ratio, sigma = _stationary_check(model, omega, _noise("relative_intensity", spectrum),
                                     response.position_variance_m2, response.covariance_lab_t0, seed=3)
    assert np.all(np.abs(ratio - 1) < N_SIGMA * sigma), (ratio, sigma)


@pytest.mark.parametrize("source,level,duration,target_growth", [
    ("relative_intensity", 3e-9, 150e-6, 0.7), ("rotation_phase", 1e-10, 600e-6, 0.15),
    ("pointing", 2e-23, 150e-6, 2.0)])
def test_heating_rates_at_low_pressure(source, level, duration, target_growth):
    """1e-5 mbar, no recoil: from the stationary (thermal) state, heat with white noise.

    Phase noise is white up to 1/(2 dt) = 50 MHz here, so its variance is S / (2 dt) =
    0.005 rad^2: passed to the prediction (saddle averaged over angle), with first-order
    fluctuations good to (2 sigma)^2 = 2 %; its rate has a relative sigma of ~20 %.

    Simulated per-mode occupations n_k(t) (rotating frame, per particle, averaged) against the exact
    transient of the second moments; and the mean heating rate (n(t) - n(0)) / t of the same
    particles against the predicted (n_pred(t) - n_pred(0)) / t (whose t -> 0 limit is
    white_response's heating rate, tests/test_noise_response.py)."""
    model = load_model(MODELS / "paper_feedback.yaml", overrides={"forces.photon_recoil": False})
    omega = 1.5 * model.omega_c_closed_form()
    n, dt = 400, 10e-9
    levels = nm.NoiseLevels.only(source, level)
    if source == "rotation_phase":
        levels = nm.NoiseLevels(rotation_phase=level, phase_variance_rad2=level / (2 * dt))
    start = nr.white_response(model, omega, nm.NoiseLevels()).covariance_lab_t0
    ds = simulate(model, omega=omega, duration_s=duration, dt_s=dt, n_particles=n, seed=11,
                  plant="linear", save_every=round(duration / 10e-9), initial=_start(model, start, n, 5),
                  technical_noise=_noise(source, Spectrum(unit=UNITS[source], level=level)))
    modes = normal_modes(model, omega)
    states = np.concatenate([ds["position"].values, ds["velocity"].values], axis=-1)
    states = states - model.equilibrium_state
    tinv = inverse_frame_transform(ds["theta"].values, omega)  # (time, 6, 6)
    rotating = np.einsum("tij,tpj->tpi", tinv, states)
    per_particle = modes.occupations(np.einsum("tpi,tpj->tpij", rotating, rotating))  # (time, p, mode)
    predicted_cov = nr.second_moments(model, omega, levels, start, [0.0, duration])
    tinv_pred = inverse_frame_transform(np.array([0.0, omega * duration]), omega)
    predicted = modes.occupations(tinv_pred @ predicted_cov @ np.swapaxes(tinv_pred, 1, 2))
    heated = [0, 1] if source != "relative_intensity" else [0, 1, 2]
    growth = predicted[1, :2] / predicted[0, :2] - 1  # the transverse modes heat visibly
    assert np.all(growth > target_growth * 0.5)
    final = per_particle[-1].mean(axis=0)
    final_sigma = per_particle[-1].std(axis=0, ddof=1) / math.sqrt(n)
    assert np.all(np.abs(final - predicted[1]) < N_SIGMA * final_sigma), (final, predicted[1], final_sigma)
    gained = per_particle[-1] - per_particle[0]
    rate = gained.mean(axis=0) / duration
    rate_sigma = gained.std(axis=0, ddof=1) / math.sqrt(n) / duration
    rate_predicted = (predicted[1] - predicted[0]) / duration
    assert np.all(np.abs(rate[heated] - rate_predicted[heated]) < N_SIGMA * rate_sigma[heated]), (
        rate, rate_predicted, rate_sigma)
