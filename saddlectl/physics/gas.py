"""Gas damping of a sphere from the continuum to the free-molecular regime."""

from __future__ import annotations

import math

from scipy import constants as sc

# molar mass [kg/mol], Sutherland viscosity law mu_ref [Pa s] at T_ref [K] with constant S [K]
# (White, *Viscous Fluid Flow*, 3rd ed., Table 1-2).
GASES: dict[str, tuple[float, float, float, float]] = {
    "air": (28.97e-3, 1.716e-5, 273.15, 110.4),
    "nitrogen": (28.01e-3, 1.663e-5, 273.15, 107.0),
    "argon": (39.95e-3, 2.125e-5, 273.15, 144.0),
    "helium": (4.003e-3, 1.870e-5, 273.15, 79.4),
}


def viscosity(species: str, temperature_K: float) -> float:
    """Dynamic viscosity [Pa s] from Sutherland's law."""
    _, mu_ref, t_ref, s = GASES[species]
    return mu_ref * (temperature_K / t_ref) ** 1.5 * (t_ref + s) / (temperature_K + s)


def mean_free_path(species: str, pressure_Pa: float, temperature_K: float) -> float:
    """Mean free path [m] of the gas molecules, l = (mu / p) sqrt(pi k_B T / (2 m_gas))."""
    molar_mass = GASES[species][0]
    m_gas = molar_mass / sc.N_A
    return viscosity(species, temperature_K) / pressure_Pa * math.sqrt(
        math.pi * sc.k * temperature_K / (2.0 * m_gas))


def damping_rate(species: str, pressure_Pa: float, temperature_K: float, radius_m: float,
                 mass_kg: float) -> float:
    """Momentum damping rate gamma [1/s] of a sphere in a gas, valid at any Knudsen number.

    gamma = (6 pi mu a / m) * 0.619 / (0.619 + Kn) * (1 + c_K),
    c_K = 0.31 Kn / (0.785 + 1.152 Kn + Kn^2), Kn = l / a,
    the kinetic-theory result of Beresnev, Chernyak & Fomyagin, Phys. Fluids A 2, 2181 (1990),
    in the form used for levitated nanoparticles by Li, Kheifets & Raizen, Nat. Phys. 7, 527 (2011)
    and Gieseler et al., PRL 109, 103603 (2012). It tends to Stokes' law (Kn -> 0) and to the
    Epstein free-molecular limit gamma ~ p (Kn -> infinity).

    Parameters
    ----------
    species : str
        Gas name (a key of :data:`GASES`).
    pressure_Pa, temperature_K : float
        Gas pressure [Pa] and temperature [K].
    radius_m, mass_kg : float
        Sphere radius [m] and mass [kg].
    """
    mu = viscosity(species, temperature_K)
    kn = mean_free_path(species, pressure_Pa, temperature_K) / radius_m
    c_k = 0.31 * kn / (0.785 + 1.152 * kn + kn**2)
    return 6.0 * math.pi * mu * radius_m / mass_kg * 0.619 / (0.619 + kn) * (1.0 + c_k)
