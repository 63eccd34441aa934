"""Noise strengths of a setup at its equilibrium: force noise (gas + photon recoil) and detection imprecision.

These are physics of the setup (:class:`~saddlectl.model.TrapModel`), used alike by the simulator,
the controllers and the protocols. The PSDs here are two-sided white intensities
(``<F(t) F(t')> = S delta(t - t')``, units N^2 s and m^2 s); a one-sided PSD per Hz is twice these.
"""

from __future__ import annotations

import numpy as np
from scipy import constants as sc

from saddlectl.errors import ConfigError
from saddlectl.physics import noise
from saddlectl.physics.focusing import local_wavevector_per_m


def equilibrium_intensity(model) -> float:
    """Intensity [W/m^2] at the equilibrium point."""
    return float(model.symbolic.intensity(model.equilibrium_state[:3], 0.0))


def recoil_force_psd(model) -> np.ndarray:
    """Two-sided photon-recoil force PSD [N^2 s] per lab axis at the equilibrium intensity.

    The absorbed photon carries the local wavevector of the field at the equilibrium
    (:func:`saddlectl.physics.focusing.local_wavevector_per_m`), not the plane wave's k.
    """
    scattered = model.sigma_scat_m2 * equilibrium_intensity(model)
    k_local = local_wavevector_per_m(model.beam, model.equilibrium_state[:3])
    return np.array(noise.recoil_force_psd(scattered, model.beam.wavelength_m,
                                           model.setup.laser.polarization,
                                           absorbed_wavevector_per_m=k_local))


def force_noise_psd(model, recoil: bool | None = None) -> np.ndarray:
    """Two-sided white force PSD [N^2 s] per lab axis: thermal, plus recoil if enabled.

    ``recoil=None`` follows the setup's ``forces.photon_recoil``. The recoil term is evaluated at
    the equilibrium intensity (the particle stays near it when trapped).
    """
    thermal = noise.thermal_force_psd(model.mass_kg, model.damping_rate_per_s, model.temperature_K)
    use_recoil = model.setup.forces.photon_recoil if recoil is None else recoil
    return thermal + (recoil_force_psd(model) if use_recoil else 0.0)


def imprecision_psd(model) -> np.ndarray:
    """Two-sided position imprecision PSD [m^2 s] per lab axis from the detection efficiencies.

    S_imp,i = hbar^2 / (4 eta_i S_ba,i): a detector of efficiency eta_i sits a factor 1/eta_i above
    the Heisenberg limit S_imp S_ba = hbar^2/4 of a continuous position measurement (two-sided
    PSDs; Clerk et al., Rev. Mod. Phys. 82, 1155 (2010), Sec. IV; Tebbenjohanns et al., PRL 124,
    013603 (2020)), the backaction S_ba,i being the photon-recoil force PSD along i
    (:func:`recoil_force_psd`).
    """
    detection = model.setup.detection
    if detection is None:
        raise ConfigError("detection: the setup has no detection section (efficiency x, y, z)")
    eta = np.array(detection.efficiency.as_tuple())
    return sc.hbar**2 / (4.0 * eta * recoil_force_psd(model))
