"""Noise strengths of numbers: thermal force (fluctuation–dissipation), photon recoil, detection imprecision.

The PSDs here are two-sided white intensities (``<F(t) F(t')> = S delta(t - t')``, units N^2 s and
m^2 s); a one-sided PSD per Hz is twice these. The strengths of a setup at its equilibrium are
cached properties of :class:`~saddlectl.model.TrapModel` (``force_psd_two_sided``, ...).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import constants as sc


def thermal_force_psd(mass_kg: float, damping_rate_per_s: float, temperature_K: float) -> float:
    """Two-sided white force-noise intensity S_F = 2 m gamma k_B T [N^2 s] of each axis.

    Fluctuation–dissipation: <F_i(t) F_j(t')> = S_F delta_ij delta(t - t'), the paper's
    Eq. (thermalCorrelation); the stationary velocity variance is then k_B T / m.
    """
    return 2.0 * mass_kg * damping_rate_per_s * sc.k * temperature_K


def thermal_velocity(mass_kg: float, temperature_K: float) -> float:
    """Thermal velocity spread sqrt(k_B T / m) [m/s] of one axis."""
    return math.sqrt(sc.k * temperature_K / mass_kg)


def recoil_axis_weights(polarization, *, absorbed_wavevector_ratio=(0.0, 0.0, 1.0)
                        ) -> tuple[float, float, float]:
    """Share of (hbar k)^2 per scattered photon in the momentum variance along x, y, z.

    A dipole oscillating along the unit vector p emits with the sin^2 pattern, for which
    ``<n n^T> = (2 I - p p^T) / 5``: 1/5 along p and 2/5 for the two perpendicular axes; the
    absorbed photon adds a kick of hbar k_abs with Poisson statistics (variance (hbar k_abs,i)^2
    per photon along i). For a plane wave k_abs = k e_z, hence (1/5, 2/5, 2/5 + 1) for polarisation
    along x (Jain et al., PRL 116, 243601 (2016); Seberson & Robicheaux, PRA 102, 033505 (2020));
    in a focus k_abs is the local phase gradient of the field at the particle
    (:func:`saddlectl.physics.focusing.local_wavevector_per_m`; on the axis of a Gaussian focus
    ``k - 1 / (z_R (1 + zeta^2))``, the Gouy phase's slope). A linear polarisation at angle psi
    from x has ``p = (cos psi, sin psi, 0)``; circular polarisation is the average of two
    perpendicular linear ones, (3/10, 3/10, 2/5) plus the absorbed part.

    Parameters
    ----------
    polarization : {"x", "y", "circular"} or float
        Lab axis, circular, or the angle psi of a linear polarisation from x [rad].
    absorbed_wavevector_ratio : sequence of 3 floats
        k_abs / k per lab axis (dimensionless; default the plane wave along +z).
    """
    absorbed = np.asarray(absorbed_wavevector_ratio, float) ** 2
    if polarization == "circular":
        emitted = np.array([0.3, 0.3, 0.4])
    else:
        psi = float({"x": 0.0, "y": math.pi / 2}.get(polarization, polarization))
        c2, s2 = math.cos(psi) ** 2, math.sin(psi) ** 2
        emitted = np.array([(2.0 - c2) / 5.0, (2.0 - s2) / 5.0, 0.4])
    return tuple(float(w) for w in emitted + absorbed)


def recoil_force_psd(scattered_power_W: float, wavelength_m: float, polarization: str, *,
                     absorbed_wavevector_per_m=None) -> tuple[float, float, float]:
    """Two-sided white photon-recoil force-noise intensities [N^2 s] along lab x, y, z.

    S_i = w_i (hbar k)^2 Gamma, with the photon scattering rate Gamma = P_scat / (hbar omega) and
    the weights w_i of :func:`recoil_axis_weights`; the heating rate is dE_i/dt = S_i / (2 m).

    Parameters
    ----------
    scattered_power_W : float
        Scattered power [W].
    wavelength_m : float
        Vacuum wavelength [m].
    polarization : {"x", "y", "circular"} or float
        As in :func:`recoil_axis_weights`.
    absorbed_wavevector_per_m : sequence of 3 floats, optional
        Local wavevector [1/m] of the field at the particle (the absorbed photon's momentum /
        hbar); default the plane wave (0, 0, 2 pi / lambda).
    """
    k = 2.0 * math.pi / wavelength_m
    photon_energy = sc.hbar * sc.c * k
    rate = scattered_power_W / photon_energy
    ratio = (0.0, 0.0, 1.0) if absorbed_wavevector_per_m is None else (
        np.asarray(absorbed_wavevector_per_m, float) / k)
    return tuple(w * (sc.hbar * k) ** 2 * rate
                 for w in recoil_axis_weights(polarization, absorbed_wavevector_ratio=ratio))



def imprecision_psd(backaction_psd_N2_s, efficiency) -> np.ndarray:
    """Two-sided position imprecision PSDs [m^2 s] of detectors of given efficiencies, per axis.

    S_imp,i = hbar^2 / (4 eta_i S_ba,i): a detector of efficiency eta_i sits a factor 1/eta_i above
    the Heisenberg limit S_imp S_ba = hbar^2/4 of a continuous position measurement (two-sided
    PSDs; Clerk et al., Rev. Mod. Phys. 82, 1155 (2010), Sec. IV; Tebbenjohanns et al., PRL 124,
    013603 (2020)), the backaction S_ba,i being the photon-recoil force PSD along i
    (:func:`recoil_force_psd`).

    Parameters
    ----------
    backaction_psd_N2_s : array_like
        Two-sided backaction (photon-recoil) force PSDs S_ba,i [N^2 s], > 0.
    efficiency : array_like
        Detection efficiencies eta_i (dimensionless), in (0, 1], broadcast against the PSDs.

    Returns
    -------
    ndarray
        S_imp,i [m^2 s].
    """
    eta = np.asarray(efficiency, float)
    return sc.hbar**2 / (4.0 * eta * np.asarray(backaction_psd_N2_s, float))
