"""The gas pressure at which gas heating of a normal mode equals its photon-recoil heating."""

from __future__ import annotations

import math

import numpy as np
from scipy import constants as sc
from scipy import optimize

from saddlectl.quantum.heating import mode_heating_rates

__all__ = ["gas_recoil_crossover_pressure_Pa"]

#: bracket of the root find [Pa]
PRESSURE_BRACKET_PA = (1e-15, 1e7)


def gas_recoil_crossover_pressure_Pa(model, modes, recoil_rates) -> np.ndarray:
    """Pressure [Pa] at which gas heating equals photon-recoil heating, per normal mode.

    The gas heating rate of mode k is ``Gamma_gas,k = r_k S_th`` with ``r_k`` the heating per unit
    isotropic two-sided force PSD (:func:`~saddlectl.quantum.heating.mode_heating_rates` at 1 N^2 s)
    and ``S_th = 2 m k_B T gamma(p)``; the root of ``gamma(p) = Gamma_rec,k / (2 m k_B T r_k)`` in
    log p (Brent, :data:`PRESSURE_BRACKET_PA`), with the gas damping rate of the setup's gas and
    sphere (:func:`saddlectl.physics.gas.damping_rate`).

    Parameters
    ----------
    model : TrapModel
    modes : NormalModes
        The normal modes of the rotating-frame Hamiltonian.
    recoil_rates : array_like (3,)
        Photon-recoil heating rate per mode [quanta/s].

    Returns
    -------
    ndarray (3,)
        Crossover pressure per mode [Pa]; NaN where the bracket holds no root.
    """
    from saddlectl.physics import gas

    per_psd = mode_heating_rates(modes, 1.0)  # quanta/s per N^2 s of isotropic force noise
    p = model.setup.particle
    g = model.setup.gas
    out = np.full(3, np.nan)
    for k in range(3):
        gamma_star = recoil_rates[k] / per_psd[k] / (2 * model.mass_kg * sc.k * model.temperature_K)

        def excess(log_p, gamma_star=gamma_star):
            return math.log(gas.damping_rate(g.species, math.exp(log_p), g.temperature, p.radius,
                                             model.mass_kg) / gamma_star)

        lo, hi = (math.log(v) for v in PRESSURE_BRACKET_PA)
        if excess(lo) < 0 < excess(hi):
            out[k] = math.exp(optimize.brentq(excess, lo, hi, xtol=1e-12))
    return out
