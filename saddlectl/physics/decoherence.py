"""Decoherence functions: the localisation rate Gamma(Delta) of a superposition of two positions.

A translation-invariant decoherence process adds to the master equation the term
``d rho(r, r')/dt = -Gamma(r - r') rho(r, r')``. For random momentum kicks q at a rate
``gamma`` with a distribution p(q), ``Gamma(Delta) = gamma (1 - <exp(i q . Delta / hbar)>)``
(Joos & Zeh, Z. Phys. B 59, 223 (1985); Schlosshauer, *Decoherence and the quantum-to-classical
transition*, Springer 2007, ch. 3). Two limits:

* quadratic, ``Gamma = Lambda |Delta|^2``, while Delta is small against hbar / q, with
  ``Lambda = S / (2 hbar^2)`` for a two-sided white force PSD S [N^2 s] (the momentum diffusion
  of the Gaussian model, ``<F F> = S delta``): this is the Gaussian (Lyapunov) propagation;
* saturated, ``Gamma = gamma`` (the kick rate), once Delta exceeds hbar / q: one kick destroys the
  coherence, and no more than one per kick.

Gas collisions: q is of the order of the gas molecules' thermal momentum, so the saturation sets in
near their thermal wavelength (a few pm for air at room temperature; Romero-Isart, PRA 84, 052121
(2011), Sec. II; Schlosshauer, Sec. 3.4). :func:`gas_decoherence_function` interpolates with the
Gaussian form ``Gamma(Delta) = gamma [1 - exp(-|Delta|^2 / (4 a^2))]`` of Romero-Isart (2011), Sec. II
(the form of the GRW/CSL localisation models), exact for kicks with an isotropic Gaussian
distribution of per-axis variance ``hbar^2 / (2 a^2)``; a is fixed by the two limits,
``4 a^2 = gamma / Lambda``, so that the quadratic limit is the gas noise of the Gaussian model.

Photon recoil: the kicks are hbar k with k = 2 pi / lambda, so the saturation length is
lambda / (2 pi) (~250 nm at 1550 nm); at the sub-nm separations of the expanded states the
quadratic limit holds to (k Delta)^2 ~ 1e-5 and the Gaussian propagation is exact there.
:func:`recoil_decoherence_function` is the full function (dipole emission pattern and the absorbed
photon), for checks.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import constants as sc

from saddlectl.errors import ConfigError
from saddlectl.physics.gas import GASES


def localization_rate(force_psd_N2_s) -> np.ndarray:
    """Quadratic localisation coefficient Lambda = S / (2 hbar^2) [1/(m^2 s)] per axis.

    Parameters
    ----------
    force_psd_N2_s : float or array
        Two-sided white force PSD S [N^2 s] (``<F(t) F(t')> = S delta(t - t')``).
    """
    return np.asarray(force_psd_N2_s, float) / (2.0 * sc.hbar**2)


def gas_collision_rate(species: str, pressure_Pa: float, temperature_K: float,
                       radius_m: float) -> float:
    """Rate [1/s] at which gas molecules hit a sphere: n v_mean pi a^2 (kinetic theory).

    ``n = p / (k_B T)``, ``v_mean = sqrt(8 k_B T / (pi m_gas))``; the molecules' own size is
    neglected against the sphere's radius a.

    Parameters
    ----------
    species : str
        Gas name (a gas species of the setup schema, e.g. ``air``).
    pressure_Pa, temperature_K : float
        Gas pressure [Pa] and temperature [K].
    radius_m : float
        Sphere radius [m].
    """
    if species not in GASES:
        raise ConfigError(f"gas.species: got {species!r}, expected one of {', '.join(GASES)}")
    m_gas = GASES[species][0] / sc.N_A
    v_mean = math.sqrt(8.0 * sc.k * temperature_K / (math.pi * m_gas))
    return pressure_Pa / (sc.k * temperature_K) * v_mean * math.pi * radius_m**2


def gas_saturation_length_m(collision_rate_per_s: float, localization_per_m2_s: float) -> float:
    """Length a [m] of the Gaussian interpolation: ``4 a^2 = gamma / Lambda``."""
    return 0.5 * math.sqrt(collision_rate_per_s / localization_per_m2_s)


def gas_decoherence_function(separation_m, *, collision_rate_per_s: float,
                             localization_per_m2_s: float) -> np.ndarray:
    """Gas-collision decoherence function Gamma(Delta) [1/s] (Gaussian interpolation).

    ``Gamma = gamma [1 - exp(-Lambda |Delta|^2 / gamma)]``: ``Lambda |Delta|^2`` for small
    separations, ``gamma`` (every collision decoheres) for large ones (module docstring).

    Parameters
    ----------
    separation_m : array (..., 3)
        Separation vectors Delta = r - r' [m] (lab frame).
    collision_rate_per_s : float
        Collision rate gamma [1/s] (:func:`gas_collision_rate`).
    localization_per_m2_s : float
        Quadratic coefficient Lambda [1/(m^2 s)] of the gas noise (:func:`localization_rate`).

    Returns
    -------
    ndarray (...)
        Gamma [1/s].
    """
    d2 = np.sum(np.asarray(separation_m, float) ** 2, axis=-1)
    if collision_rate_per_s <= 0:
        return np.zeros_like(d2)
    return -collision_rate_per_s * np.expm1(-localization_per_m2_s * d2 / collision_rate_per_s)


def quadratic_decoherence_function(separation_m, *, localization_per_m2_s) -> np.ndarray:
    """Quadratic decoherence function sum_i Lambda_i Delta_i^2 [1/s] (the Gaussian model).

    Parameters
    ----------
    separation_m : array (..., 3)
        Separation vectors [m].
    localization_per_m2_s : float or array (3,)
        Lambda per lab axis [1/(m^2 s)].
    """
    d = np.asarray(separation_m, float)
    return np.sum(np.broadcast_to(localization_per_m2_s, (3,)) * d**2, axis=-1)


def recoil_decoherence_function(separation_m, *, scattering_rate_per_s: float, wavelength_m: float,
                                polarization_vector=(1.0, 0.0, 0.0), axial_wavenumber_per_m=None,
                                n_angles: int = 48) -> np.ndarray:
    """Photon-recoil decoherence function Gamma(Delta) [1/s] of a dipole scatterer.

    Each scattered photon carries hbar k n with n drawn from the dipole pattern
    ``(3 / 8 pi) |n x p|^2`` and the absorbed one hbar k_z along +z, so
    ``Gamma = R [1 - <cos(k n . Delta)>] + R [1 - cos(k_z Delta_z)]`` (the phase of the absorbed
    kick's mean is the radiation-pressure force, not decoherence). Quadratic limit:
    ``R k^2 [Delta' <n n'> Delta + (k_z / k)^2 Delta_z^2] / 2``, the recoil PSD's
    ``Lambda_i = S_i / (2 hbar^2)`` (:func:`saddlectl.physics.noise.recoil_force_psd`).

    Parameters
    ----------
    separation_m : array (..., 3)
        Separations [m].
    scattering_rate_per_s : float
        Photon scattering rate R [1/s].
    wavelength_m : float
        Vacuum wavelength [m].
    polarization_vector : sequence of 3 floats
        Real unit vector p of the induced dipole.
    axial_wavenumber_per_m : float, optional
        Wavenumber k_z [1/m] of the absorbed photon along z (default 2 pi / lambda: a plane wave;
        in a focus the local phase gradient, :func:`saddlectl.physics.focusing.local_wavevector_per_m`).
    n_angles : int
        Gauss-Legendre nodes in cos(theta) (and twice as many in phi) of the angular average.
    """
    k = 2.0 * math.pi / wavelength_m
    kz = k if axial_wavenumber_per_m is None else float(axial_wavenumber_per_m)
    p = np.asarray(polarization_vector, float)
    p = p / np.linalg.norm(p)
    mu, w_mu = np.polynomial.legendre.leggauss(n_angles)
    phi = np.linspace(0.0, 2.0 * math.pi, 2 * n_angles, endpoint=False)
    st = np.sqrt(1.0 - mu**2)
    n = np.stack(np.broadcast_arrays(st[:, None] * np.cos(phi), st[:, None] * np.sin(phi),
                                     mu[:, None]), axis=-1).reshape(-1, 3)
    weight = (np.repeat(w_mu, phi.size) * (2.0 * math.pi / phi.size)
              * 3.0 / (8.0 * math.pi) * (1.0 - (n @ p) ** 2))
    d = np.asarray(separation_m, float)
    emitted = 1.0 - np.cos(k * d @ n.T) @ weight
    absorbed = 1.0 - np.cos(kz * d[..., 2])
    return scattering_rate_per_s * (emitted + absorbed)
