"""Decoherence functions: the gas's quadratic and saturated limits, the photon recoil's quadratic one."""

import math

import numpy as np
import pytest
import scipy.constants as sc

from saddlectl.physics import decoherence, noise


def test_gas_function_limits():
    """Lambda Delta^2 well below the saturation length a, gamma well above it; a = sqrt(gamma/Lambda)/2."""
    gamma, lam = 809.0, 2.0e25
    a = decoherence.gas_saturation_length_m(gamma, lam)
    assert 4 * a**2 * lam == pytest.approx(gamma, rel=1e-14)
    small = np.array([[1e-3 * a, 0, 0], [0, 2e-3 * a, 1e-3 * a]])
    rates = decoherence.gas_decoherence_function(small, collision_rate_per_s=gamma,
                                                 localization_per_m2_s=lam)
    np.testing.assert_allclose(rates, lam * np.sum(small**2, axis=-1), rtol=1e-5)
    big = np.array([[30 * a, 0, 0], [0, 0, 1e3 * a]])
    np.testing.assert_allclose(decoherence.gas_decoherence_function(
        big, collision_rate_per_s=gamma, localization_per_m2_s=lam), gamma, rtol=1e-12)


def test_gas_collision_rate_kinetic_theory():
    """Table I particle at 1e-9 mbar of air, 293 K: n v_mean pi a^2 (a closed form by hand)."""
    m_air = 28.97e-3 / sc.N_A
    n = 1e-7 / (sc.k * 293.0)
    v_mean = math.sqrt(8 * sc.k * 293.0 / (math.pi * m_air))
    rate = decoherence.gas_collision_rate("air", 1e-7, 293.0, 150e-9)
    assert rate == pytest.approx(n * v_mean * math.pi * (150e-9) ** 2, rel=1e-12)
    assert 700 < rate < 900  # ~809 /s


@pytest.mark.parametrize("polarization,p", [("x", (1, 0, 0)), ("y", (0, 1, 0))])
def test_recoil_function_is_quadratic_with_the_recoil_psd(polarization, p):
    """At separations << lambda / 2 pi the full function is Lambda_i Delta_i^2 with the PSD's weights."""
    wavelength, rate, kz = 1550e-9, 1e9, 0.83 * 2 * math.pi / 1550e-9
    psd = np.array(noise.recoil_force_psd(rate * sc.h * sc.c / wavelength, wavelength, polarization,
                                          absorbed_wavevector_per_m=(0, 0, kz)))
    lam = decoherence.localization_rate(psd)
    for d in ([1e-10, 0, 0], [0, 1e-10, 0], [0, 0, 1e-10]):
        full = decoherence.recoil_decoherence_function(np.array(d), scattering_rate_per_s=rate,
                                                       wavelength_m=wavelength, polarization_vector=p,
                                                       axial_wavenumber_per_m=kz)
        quad = decoherence.quadratic_decoherence_function(np.array(d), localization_per_m2_s=lam)
        assert full == pytest.approx(quad, rel=1e-5)
    # far beyond lambda: every photon decoheres, emitted and absorbed alike (2 R on average)
    far = decoherence.recoil_decoherence_function(np.array([0.0, 0.0, 1e-3]), scattering_rate_per_s=rate,
                                                  wavelength_m=wavelength, polarization_vector=p)
    assert 0 < far < 2.1 * rate
