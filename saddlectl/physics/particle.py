"""Optical and mechanical properties of a dipolar dielectric sphere."""

from __future__ import annotations

import math

import numpy as np
from scipy import constants as sc
from scipy import special


def sphere_volume(radius_m: float) -> float:
    """Volume of a sphere [m^3] of radius ``radius_m`` [m]."""
    return 4.0 / 3.0 * math.pi * radius_m**3


def sphere_radius(volume_m3: float) -> float:
    """Radius [m] of a sphere of volume ``volume_m3`` [m^3] (the inverse of :func:`sphere_volume`)."""
    return (volume_m3 / sphere_volume(1.0)) ** (1.0 / 3.0)


def clausius_mossotti_factor(permittivity: complex) -> complex:
    """(eps - 1) / (eps + 2): a sphere's polarisability per volume in units of 3 eps0 (eps = n^2)."""
    return (permittivity - 1.0) / (permittivity + 2.0)


def clausius_mossotti(radius_m: float, permittivity: complex) -> complex:
    """Static (quasi-static) polarisability of a sphere, alpha_0 = 4 pi eps0 a^3 (eps-1)/(eps+2).

    Parameters
    ----------
    radius_m : float
        Sphere radius a [m].
    permittivity : complex
        Relative permittivity eps = n^2 of the sphere (medium: vacuum).

    Returns
    -------
    complex
        alpha_0 [F m^2] (SI, so that the dipole moment is p = alpha E).
    """
    return 4.0 * math.pi * sc.epsilon_0 * radius_m**3 * clausius_mossotti_factor(permittivity)


def polarizability(radius_m: float, refractive_index: complex, wavelength_m: float) -> complex:
    """Polarisability with the radiative correction (dynamic depolarisation and radiation reaction).

    alpha = alpha_0 / (1 - k^2 alpha_0 / (4 pi eps0 a) - i k^3 alpha_0 / (6 pi eps0)), the
    "modified long-wavelength approximation" of Meier & Wokaun, Opt. Lett. 8, 581 (1983); see also
    Albaladejo et al., Opt. Express 18, 3556 (2010) and Jones, Marago & Volpe, *Optical Tweezers*
    (CUP 2015), ch. 3. The radiation-reaction term makes Im(alpha) > 0 even for a lossless sphere, so
    that the optical theorem holds (sigma_ext = sigma_scat).

    Parameters
    ----------
    radius_m : float
        Sphere radius [m].
    refractive_index : complex
        n + i kappa of the sphere at the wavelength.
    wavelength_m : float
        Vacuum wavelength [m].

    Returns
    -------
    complex
        alpha [F m^2].
    """
    k = 2.0 * math.pi / wavelength_m
    alpha0 = clausius_mossotti(radius_m, complex(refractive_index) ** 2)
    correction = (k**2 * alpha0 / (4.0 * math.pi * sc.epsilon_0 * radius_m)
                  + 1j * k**3 * alpha0 / (6.0 * math.pi * sc.epsilon_0))
    return alpha0 / (1.0 - correction)


def extinction_cross_section(alpha: complex, wavelength_m: float) -> float:
    """Extinction cross-section sigma_ext = k Im(alpha) / eps0 [m^2] (optical theorem, dipole)."""
    k = 2.0 * math.pi / wavelength_m
    return k * alpha.imag / sc.epsilon_0


def scattering_cross_section(alpha: complex, wavelength_m: float) -> float:
    """Scattering cross-section sigma_scat = k^4 |alpha|^2 / (6 pi eps0^2) [m^2] (dipole)."""
    k = 2.0 * math.pi / wavelength_m
    return k**4 * abs(alpha) ** 2 / (6.0 * math.pi * sc.epsilon_0**2)


def mie_coefficients(size_parameter: float, refractive_index: complex, n_max: int = 2
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Mie coefficients a_n, b_n (n = 1 .. n_max) of a sphere in vacuum (Bohren & Huffman, Eq. 4.53).

    ``a_n = [m psi_n(mx) psi_n'(x) - psi_n(x) psi_n'(mx)] / [m psi_n(mx) xi_n'(x) - xi_n(x) psi_n'(mx)]``,
    ``b_n`` with m moved to the other terms, from the Riccati-Bessel functions psi_n = rho j_n and
    xi_n = rho h_n^(1) (time factor exp(-i omega t), so Im n >= 0 absorbs). Direct evaluation,
    accurate for the small orders and size parameters x <~ 10 of a dipolar particle.

    Parameters
    ----------
    size_parameter : float
        x = 2 pi a / lambda (dimensionless).
    refractive_index : complex
        n + i kappa of the sphere.
    n_max : int
        Highest order.

    Returns
    -------
    a, b : ndarray (n_max,) of complex
        a_1 .. a_n_max (electric multipoles) and b_1 .. b_n_max (magnetic).
    """
    x, m = float(size_parameter), complex(refractive_index)
    n = np.arange(1, n_max + 1)

    def psi(rho):  # (psi_n, psi_n') of rho j_n(rho)
        j, dj = special.spherical_jn(n, rho), special.spherical_jn(n, rho, derivative=True)
        return rho * j, j + rho * dj

    def xi(rho):  # (xi_n, xi_n') of rho h_n^(1)(rho)
        h = special.spherical_jn(n, rho) + 1j * special.spherical_yn(n, rho)
        dh = (special.spherical_jn(n, rho, derivative=True)
              + 1j * special.spherical_yn(n, rho, derivative=True))
        return rho * h, h + rho * dh

    (p_x, dp_x), (p_mx, dp_mx), (x_x, dx_x) = psi(x), psi(m * x), xi(x)
    a = (m * p_mx * dp_x - p_x * dp_mx) / (m * p_mx * dx_x - x_x * dp_mx)
    b = (p_mx * dp_x - m * p_x * dp_mx) / (p_mx * dx_x - m * x_x * dp_mx)
    return a, b


def mie_dipole_polarizability(radius_m: float, refractive_index: complex,
                              wavelength_m: float) -> complex:
    """The exact electric-dipole polarisability alpha = 6 pi eps0 i a_1 / k^3 [F m^2] of a sphere.

    The dipole term of the Mie series (:func:`mie_coefficients`): it reduces to
    :func:`polarizability` (the corrected dipole) to order x^3 beyond the Clausius-Mossotti
    value, and holds the optical theorem for the dipole term exactly. What the dipole picture
    leaves out, the magnetic dipole b_1 and the electric quadrupole a_2, is
    :func:`multipole_error`.

    Parameters
    ----------
    radius_m : float
        Sphere radius [m].
    refractive_index : complex
        n + i kappa at the wavelength.
    wavelength_m : float
        Vacuum wavelength [m].
    """
    k = 2.0 * math.pi / wavelength_m
    a, _ = mie_coefficients(k * radius_m, refractive_index, n_max=1)
    return complex(6.0j * math.pi * sc.epsilon_0 * a[0] / k**3)


#: |b_1 / a_1| or |a_2 / a_1| above which ``saddlectl info`` warns that the dipole model is off
MULTIPOLE_WARNING = 0.05


def multipole_error(radius_m: float, refractive_index: complex,
                    wavelength_m: float) -> tuple[float, float]:
    """(|b_1 / a_1|, |a_2 / a_1|): the magnetic-dipole and electric-quadrupole terms against a_1.

    The relative size of the first terms the dipole model omits (dimensionless), its error
    estimate: ~x^2 (n^2 + 2) / 30 and ~x^2 (n^2 + 2) / (10 (2 n^2 + 3)) for small x.

    Parameters
    ----------
    radius_m : float
        Sphere radius [m].
    refractive_index : complex
        n + i kappa at the wavelength.
    wavelength_m : float
        Vacuum wavelength [m].
    """
    a, b = mie_coefficients(2.0 * math.pi * radius_m / wavelength_m, refractive_index, n_max=2)
    return float(abs(b[0] / a[0])), float(abs(a[1] / a[0]))


#: ``particle.polarizability`` -> alpha(radius [m], n, wavelength [m]) [F m^2]
POLARIZABILITIES = {"corrected_dipole": polarizability, "mie_dipole": mie_dipole_polarizability}
