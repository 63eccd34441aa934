"""The one Monte Carlo point (saddlectl.verification.monte_carlo): survival, centring, variances."""

import numpy as np
import pytest

from saddlectl.errors import ConfigError
from saddlectl.linalg.gaussian_samples import gaussian_samples
from saddlectl.stability import noise_response as nr
from saddlectl.verification.monte_carlo import monte_carlo_point, periodic_state_check


@pytest.fixture(scope="module")
def stationary(table1):
    """Table I at 1.5 Omega_c, 200 particles started in the predicted stationary state (gas and
    recoil only)."""
    omega = 1.5 * table1.omega_c_closed_form()
    response = nr.white_response(table1, omega, nr.NoiseLevels())
    initial = gaussian_samples(response.covariance_lab_t0, 200, seed=4, mean=table1.equilibrium_state)
    return omega, response, initial


def test_stationary_variances_against_the_prediction(table1, stationary):
    """Started stationary, 200 particles keep the predicted lab variances: per axis within 4 sigma
    of the ensemble estimate plus 5 % (sigma: the spread of the per-particle time averages, the
    honest one for time-correlated samples; 5 % for the finite averaging window)."""
    omega, response, initial = stationary
    check = monte_carlo_point(table1, omega=omega, duration_s=6e-5, dt_s=1e-8, n_particles=200,
                              seed=9, save_every=50, settle_s=1e-5, initial=initial,
                              technical_noise=False, center_radius_m=1e-3)
    assert check.survival_fraction == 1.0 and check.n_survived == 200
    assert check.center_fraction == 1.0  # 1 mm: every survivor is "at the centre"
    predicted = response.position_variance_m2
    assert np.all(np.abs(check.variance_m2 - predicted) < 4 * check.sigma_m2 + 0.05 * predicted)
    # the estimate resolves the variances: sigma a few per cent of them
    assert np.all(check.sigma_m2 < 0.1 * predicted)


def test_centre_fraction_counts_the_particles_near_the_equilibrium(table1, stationary):
    """A radius far below the rms displacement holds (almost) nobody; none is asked, NaN."""
    omega, response, initial = stationary
    rms = float(np.sqrt(response.position_variance_m2.sum()))
    common = dict(omega=omega, duration_s=1e-6, dt_s=1e-8, n_particles=50, seed=2,
                  initial=initial[:50], technical_noise=False)
    tight = monte_carlo_point(table1, center_radius_m=1e-3 * rms, **common)
    assert tight.survival_fraction == 1.0 and tight.center_fraction < 0.1
    assert np.isnan(monte_carlo_point(table1, **common).center_fraction)


def test_fewer_than_two_survivors_give_no_variance(table1, stationary):
    omega, _, initial = stationary
    check = monte_carlo_point(table1, omega=omega, duration_s=1e-6, dt_s=1e-8, n_particles=1, seed=1,
                              initial=initial[:1], technical_noise=False)
    assert check.n_survived == 1
    assert np.isnan(check.variance_m2).all() and np.isnan(check.sigma_m2).all()


def test_below_the_threshold_the_thermal_ensemble_escapes(table1):
    """At 0.5 Omega_c the saddle is unstable: no particle survives 50 us, none at the centre."""
    check = monte_carlo_point(table1, omega=0.5 * table1.omega_c_closed_form(), duration_s=5e-5,
                              dt_s=1e-8, n_particles=4, seed=3, center_radius_m=table1.beam.waist_m)
    assert check.survival_fraction == 0.0 and check.center_fraction == 0.0 and check.n_survived == 0


@pytest.mark.parametrize(("options", "message"), [
    ({"settle_s": -1e-6}, r"^settle_s: got -1e-06, expected a time in \[0, duration_s = 1e-06\) s$"),
    ({"settle_s": 1e-6}, r"^settle_s: got 1e-06, expected a time in \[0, duration_s"),
    ({"center_radius_m": 0.0}, r"^center_radius_m: got 0.0, expected a radius > 0 m$"),
])
def test_bad_options_are_one_line_config_errors(table1, options, message):
    with pytest.raises(ConfigError, match=message):
        monte_carlo_point(table1, omega=1e6, duration_s=1e-6, dt_s=1e-8, n_particles=2, seed=0, **options)


def test_periodic_state_check_of_the_paraxial_trap(table1):
    """The paraxial Table I trap at 1.5 Omega_c: the periodic prediction is a stationary state
    (negative growth), and 100 particles started in it keep its variances within 4 sigma + 5 %."""
    omega = 1.5 * table1.omega_c_closed_form()
    check = periodic_state_check(table1, omega, n_particles=100, duration_s=4e-5, dt_s=1e-8,
                                 save_every=40, seed=11)
    assert check.predicted_growth_per_s < 0
    sim = check.simulated
    assert sim.survival_fraction == 1.0
    predicted = check.predicted_variance_m2
    assert np.all(np.abs(sim.variance_m2 - predicted) < 4 * sim.sigma_m2 + 0.05 * predicted)
