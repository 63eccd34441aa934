"""Expansion baselines: free flight and the lowered tweezer against closed forms."""

import math

import numpy as np
import pytest
import scipy.constants as sc

from saddlectl.physics.decoherence import quadratic_decoherence_function
from saddlectl.protocols.baselines import LoweredTweezer, free_expansion, free_expansion_exact
from saddlectl.protocols.coherence import axis_occupations

MASS = 2.6e-17  # kg
W = 2 * math.pi * np.array([2e5, 2.3e5, 8e4])  # rad/s


def _thermal(n):
    n = np.asarray(n, float)
    return np.diag(np.r_[(2 * n + 1) * sc.hbar / (2 * MASS * W), (2 * n + 1) * sc.hbar * W / (2 * MASS)])


def test_free_flight_spreads_ballistically():
    """No damping, no noise: <x^2>(t) = <x^2>(0) + <v^2>(0) t^2 and the purity stays."""
    p0 = _thermal([0.2, 0.3, 0.9])
    times = np.linspace(0, 15e-6, 4)
    curves = free_expansion(times, p0, mass_kg=MASS, damping_rate_per_s=0.0, gas_noise=np.zeros((6, 6)))
    expected = np.diag(p0)[:3][None, :] + np.diag(p0)[3:][None, :] * times[:, None] ** 2
    np.testing.assert_allclose(curves.position_std_m() ** 2, expected, rtol=1e-9)
    np.testing.assert_allclose(curves.purity(), curves.purity()[0], rtol=1e-9)
    exact = free_expansion_exact(15e-6, p0, mass_kg=MASS, damping_rate_per_s=0.0,
                                 decoherence=lambda d: np.zeros(np.shape(d)[:-1]), axis=0)
    assert exact.coherence_length_m == pytest.approx(curves.coherence_length_m()[-1, 0], rel=1e-6)


def test_tweezer_starts_with_the_saddle_purity_and_is_stationary_unlowered():
    """Per-axis occupations of the saddle state; final_ratio = 1 and no noise: nothing changes."""
    saddle = _thermal([0.25, 0.17, 0.8])
    saddle[0, 1] = saddle[1, 0] = 0.1 * saddle[0, 0]  # a correlation the tweezer does not copy
    tweezer = LoweredTweezer.from_saddle_state(saddle, frequencies_rad_s=W, mass_kg=MASS,
                                               damping_rate_per_s=0.0, slew_limit_rad_s2=1e12,
                                               final_ratio=1.0)
    np.testing.assert_allclose(axis_occupations(tweezer.covariance0, mass_kg=MASS),
                               axis_occupations(saddle, mass_kg=MASS), rtol=1e-12)
    assert tweezer.ramp_time_s == 0.0
    curves = tweezer.coherence([0.0, 7e-6], gas_psd_N2_s=np.zeros(3), recoil_psd_N2_s=np.zeros(3))
    np.testing.assert_allclose(curves.covariances[-1], tweezer.covariance0, rtol=1e-8,
                               atol=1e-12 * np.abs(tweezer.covariance0).max())


def test_tweezer_exact_quadratic_limit():
    """Lowered to 0.2: a quadratic Gamma through D equals the Gaussian with that gas noise."""
    tweezer = LoweredTweezer.from_saddle_state(_thermal([0.2, 0.2, 0.7]), frequencies_rad_s=W,
                                               mass_kg=MASS, damping_rate_per_s=10.0,
                                               slew_limit_rad_s2=1e12, final_ratio=0.2)
    lam = np.array([2e27, 2e27, 2e27])  # 1/(m^2 s): a compact state needs a strong noise
    gas = 2 * sc.hbar**2 * lam  # N^2 s
    recoil = np.array([1e-40, 2e-40, 5e-40])
    gaussian = tweezer.coherence([0.0, 15e-6], gas_psd_N2_s=gas, recoil_psd_N2_s=recoil)
    exact = tweezer.exact_coherence(15e-6, recoil_psd_N2_s=recoil, axis=0, decoherence=lambda d:
                                    quadratic_decoherence_function(d, localization_per_m2_s=lam))
    clean = tweezer.coherence([0.0, 15e-6], gas_psd_N2_s=0 * gas, recoil_psd_N2_s=recoil)
    assert gaussian.coherence_length_m()[-1, 0] < 0.95 * clean.coherence_length_m()[-1, 0]
    assert exact.coherence_length_m == pytest.approx(gaussian.coherence_length_m()[-1, 0], rel=1e-6)
