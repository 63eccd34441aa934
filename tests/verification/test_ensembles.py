"""Ensemble statistics with their sigma (saddlectl.verification.ensembles)."""

import math

import numpy as np
import pytest
import xarray as xr

from saddlectl.verification.ensembles import (
    binomial_fraction,
    particle_mean,
    sampled_rotating_states,
)


def test_particle_mean_and_sigma_of_known_values():
    m = particle_mean([[1.0, 10.0], [2.0, 20.0], [3.0, 30.0], [4.0, 40.0]])
    np.testing.assert_allclose(m.mean, [2.5, 25.0], rtol=1e-15)
    # std (ddof=1) of 1..4 is sqrt(5/3); over sqrt(4)
    np.testing.assert_allclose(m.sigma, [math.sqrt(5 / 3) / 2, 10 * math.sqrt(5 / 3) / 2], rtol=1e-14)
    assert m.n == 4
    one = particle_mean([[1.0, 2.0]])
    assert np.all(np.isnan(one.sigma)) and one.n == 1


def test_particle_mean_sigma_covers_the_true_mean():
    """Normal samples of mean 3 and sd 2: the estimate is within 5 sigma of 3 (fixed seed), and
    sigma is 2 / sqrt(n) to 5 % (the sd of a sample sd is ~ sd / sqrt(2 n))."""
    x = 3.0 + 2.0 * np.random.default_rng(11).standard_normal(4000)
    m = particle_mean(x)
    assert abs(m.mean - 3.0) < 5 * m.sigma
    assert m.sigma == pytest.approx(2.0 / math.sqrt(4000), rel=0.05)


def test_binomial_fraction():
    f = binomial_fraction([True] * 75 + [False] * 25)
    assert f.mean == 0.75 and f.sigma == pytest.approx(math.sqrt(0.75 * 0.25 / 100), rel=1e-15)
    few = binomial_fraction([True, True, False, True])  # p (1 - p) < 1/n: the resolution wins
    assert few.sigma == pytest.approx(math.sqrt(0.25 / 4), rel=1e-15)
    none = binomial_fraction([False] * 10)
    assert none.mean == 0.0 and none.sigma == pytest.approx(math.sqrt(0.1 / 10), rel=1e-15)


def _run(positions, velocities, survived):
    n_t = positions.shape[0]
    return xr.Dataset({"position": (("time", "particle", "axis"), positions),
                       "velocity": (("time", "particle", "axis"), velocities),
                       "survived": (("particle",), np.asarray(survived))},
                      coords={"time": np.arange(n_t) * 1e-6})


def test_sampled_rotating_states_turn_positions_back():
    """A particle at rest on the lab x axis, seen from a frame turned by a quarter-turn per
    sample: its rotating position is R(-theta) r, the dropped last sample is gone, the warm-up and
    the escaped particle are left out."""
    omega, fs = math.pi / 2 * 1e6, 1e6  # theta_k = k pi / 2
    pos = np.zeros((5, 2, 3))
    pos[:, :, 0] = 1.0
    pos[:, 1] = np.nan
    vel = np.zeros((5, 2, 3))
    states = sampled_rotating_states(_run(pos, vel, [True, False]), equilibrium_m=np.zeros(3),
                                     theta0_rad=0.0, omega_rad_s=omega, sample_rate_hz=fs,
                                     warmup_s=1e-6)
    np.testing.assert_array_equal(states.samples, [1, 2, 3])
    assert states.rotating.shape == (3, 1, 6)
    np.testing.assert_allclose(states.rotating[:, 0, :2], [[0.0, -1.0], [-1.0, 0.0], [0.0, 1.0]],
                               atol=1e-15)
    np.testing.assert_array_equal(states.alive, [True, False])
