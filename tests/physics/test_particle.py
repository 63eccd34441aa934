"""Mie coefficients and the exact dipole polarisability against miepython and the small-sphere limit."""

import math

import numpy as np
import pytest
import scipy.constants as sc

from saddlectl.physics import particle

miepython = pytest.importorskip("miepython")


@pytest.mark.parametrize("x,n", [(0.608, 1.4204), (0.05, 1.45), (2.0, 1.5 + 0.1j), (1.2, 2.4)])
def test_mie_coefficients_match_miepython(x, n):
    """a_1..a_3, b_1..b_3 against miepython 3 (which writes n - i kappa for absorption)."""
    a, b = particle.mie_coefficients(x, n, n_max=3)
    ref_a, ref_b = miepython.an_bn(complex(n).conjugate(), x, 3)
    np.testing.assert_allclose(a, ref_a, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(b, ref_b, rtol=1e-9, atol=1e-15)


def test_mie_dipole_tends_to_clausius_mossotti_and_keeps_the_optical_theorem():
    """Small spheres: alpha -> 4 pi eps0 a^3 (eps-1)/(eps+2) (relative error ~x^2); lossless: the
    dipole term's extinction equals its scattering (Im alpha = k^3 |alpha|^2 / (6 pi eps0))."""
    wavelength, n = 1550e-9, 1.4204
    for radius in (1e-9, 5e-9):
        x = 2 * math.pi * radius / wavelength
        alpha = particle.mie_dipole_polarizability(radius, n, wavelength)
        static = particle.clausius_mossotti(radius, n**2)
        assert alpha.real == pytest.approx(static.real, rel=3 * x**2)
    alpha = particle.mie_dipole_polarizability(150e-9, n, wavelength)
    k = 2 * math.pi / wavelength
    assert alpha.imag == pytest.approx(k**3 * abs(alpha) ** 2 / (6 * math.pi * sc.epsilon_0), rel=1e-10)


def test_multipole_error_follows_its_small_sphere_forms():
    """|b1/a1| ~ x^2 (n^2+2)/30 and |a2/a1| ~ x^2 (n^2+2) / (10 (2n^2+3)) for small x."""
    wavelength, n, radius = 1550e-9, 1.45, 10e-9
    x = 2 * math.pi * radius / wavelength
    b1, a2 = particle.multipole_error(radius, n, wavelength)
    assert b1 == pytest.approx(x**2 * (n**2 + 2) / 30, rel=0.01)
    assert a2 == pytest.approx(x**2 * (n**2 + 2) / (10 * (2 * n**2 + 3)), rel=0.01)
