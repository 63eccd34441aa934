"""The simulator check of the noise tolerances (saddlectl.verification.noise_check)."""

import numpy as np
import pytest

from saddlectl.errors import ConfigError
from saddlectl.quantum.normal_modes import normal_modes
from saddlectl.stability import coloured_noise as cn
from saddlectl.stability import noise_model as nm
from saddlectl.stability import noise_response as nr
from saddlectl.stability.tolerance import white_tolerances
from saddlectl.verification.noise_check import (
    UNITS,
    check_levels,
    noise_check_case,
    noise_check_runs,
    phase_band_edge_hz,
)


@pytest.fixture(scope="module")
def trap(table1):
    omega = 1.5 * table1.omega_c_closed_form()
    return table1, omega, white_tolerances(table1, omega, target_quanta_per_s=1e4)


def test_levels_are_the_fraction_of_what_matters(trap):
    """RIN and phase: the fraction of the mean-square limit; pointing: the fraction of the level
    that doubles <x^2> (the transverse variance is linear in the pointing level)."""
    model, omega, white = trap
    levels = check_levels(model, omega, white, fraction=0.3)
    for source in ("relative_intensity", "rotation_phase"):
        assert levels[source] == 0.3 * white[source].ms_limit
    base = nr.white_response(model, omega, nr.NoiseLevels()).position_variance_m2[0]
    doubled = nr.white_response(model, omega, nr.NoiseLevels.only("pointing", levels["pointing"] / 0.3))
    assert doubled.position_variance_m2[0] == pytest.approx(2 * base, rel=1e-6)
    with pytest.raises(ConfigError, match=r"^fraction: got 1.0, expected a number in \(0, 1\)$"):
        check_levels(model, omega, white, fraction=1.0)


def test_phase_band_ends_at_two_and_a_half_times_the_highest_transition(trap):
    model, omega, _ = trap
    assert phase_band_edge_hz(model, omega) == pytest.approx(
        5.0 * normal_modes(model, omega).frequencies_hz.max(), rel=1e-15)


def test_cases_carry_their_channels_and_predictions(trap):
    model, omega, _ = trap
    edge = phase_band_edge_hz(model, omega)
    rin = noise_check_case(model, omega, "relative_intensity", 1e-9, phase_band_edge=edge)
    white = nr.white_response(model, omega, nr.NoiseLevels.only("relative_intensity", 1e-9))
    np.testing.assert_array_equal(rin.predicted_variance_m2, white.position_variance_m2)
    np.testing.assert_array_equal(rin.covariance_lab_t0, white.covariance_lab_t0)
    assert list(rin.channels) == ["relative_intensity"] and rin.channels["relative_intensity"].level == 1e-9

    pointing = noise_check_case(model, omega, "pointing", 1e-32, phase_band_edge=edge)
    assert list(pointing.channels) == ["pointing_x", "pointing_y"]
    assert pointing.channels["pointing_x"].unit == UNITS["pointing"] == "m^2/Hz"

    phase = noise_check_case(model, omega, "rotation_phase", 1e-10, phase_band_edge=edge)
    spectrum = phase.channels["rotation_phase"]
    assert spectrum.band_hz == (1e3, edge)  # band-limited: a variance independent of the step
    coloured = cn.coloured_response(model, omega, {"rotation_phase": spectrum})
    np.testing.assert_array_equal(phase.predicted_variance_m2, coloured.position_variance_m2)
    with pytest.raises(ConfigError, match=r"^source: got 'bogus', expected one of relative_intensity"):
        noise_check_case(model, omega, "bogus", 1.0, phase_band_edge=edge)


def test_runs_are_keyed_reproducible_and_start_in_the_predicted_state(trap):
    """Every (plant, source) run; the same seed gives the same runs; two plants of a source get
    their own seeds and starts; 2000 starts sample the predicted covariance (the sample variance
    of each position has relative sigma sqrt(2/2000) = 3.2 %: within 5 sigma)."""
    model, omega, white = trap
    levels = check_levels(model, omega, white, fraction=0.3)
    options = dict(plants=["linear", "full"], n_particles=2000, duration_s=1e-5, dt_s=1e-8,
                   settle_s=5e-6, save_every=10)
    runs, predicted = noise_check_runs(model, omega, levels, seed_sequence=np.random.SeedSequence(3),
                                       **options)
    again, _ = noise_check_runs(model, omega, levels, seed_sequence=np.random.SeedSequence(3), **options)
    assert list(runs) == [f"plant_check/{p}/{s}" for s in nm.SOURCES for p in ("linear", "full")]
    linear, full = runs["plant_check/linear/pointing"], runs["plant_check/full/pointing"]
    assert linear.seed != full.seed and not np.array_equal(linear.initial, full.initial)
    for key, run in runs.items():
        np.testing.assert_array_equal(run.initial, again[key].initial)
        assert run.seed == again[key].seed and run.plant in key and run.settle_s == 5e-6
    for j, source in enumerate(nm.SOURCES):
        start = runs[f"plant_check/linear/{source}"].initial[:, :3] - model.equilibrium_state[:3]
        case = noise_check_case(model, omega, source, levels[source],
                                phase_band_edge=phase_band_edge_hz(model, omega))
        np.testing.assert_array_equal(predicted[j], case.predicted_variance_m2)
        expected = np.diag(case.covariance_lab_t0)[:3]
        assert np.all(np.abs(start.var(axis=0) / expected - 1) < 5 * np.sqrt(2 / 2000))
