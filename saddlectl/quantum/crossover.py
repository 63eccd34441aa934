"""The photon-recoil limits of the normal modes: the gas pressure at which gas heating equals
photon-recoil heating (:func:`gas_recoil_crossover_pressure_Pa`), and with it the recoil heating,
the recoil-limited occupation and the comparison with Gaussian tweezers (:func:`recoil_limits`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import constants as sc
from scipy import optimize

from saddlectl.quantum.heating import (
    RecoilComparison,
    conditional_occupations,
    mode_heating_rates,
    recoil_comparison,
)
from saddlectl.results import dataset_variable as _var

__all__ = ["RECOIL_SOURCES", "RecoilLimits", "gas_recoil_crossover_pressure_Pa", "recoil_limits"]

#: the heating sources of :meth:`RecoilLimits.variables`: the saddle, a Gaussian tweezer of the
#: same power and one of the same mode frequency
RECOIL_SOURCES = ("saddle", "tweezer_same_power", "tweezer_same_frequency")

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


@dataclass(frozen=True)
class RecoilLimits:
    """What photon recoil alone allows each normal mode (:func:`recoil_limits`).

    Attributes
    ----------
    heating_rates_quanta_per_s : ndarray (3,)
        Photon-recoil heating rate per mode [quanta/s].
    limited_occupations : ndarray (3,)
        Conditional-state occupation with ideal detection (eta = 1 on every axis, imprecision
        ``hbar^2 / (4 S_rec)``) and no gas: the floor of feedback against recoil alone.
    crossover_pressure_Pa : ndarray (3,)
        Pressure at which gas heating equals recoil heating [Pa]
        (:func:`gas_recoil_crossover_pressure_Pa`; NaN where none).
    comparison : RecoilComparison
        The same heating next to Gaussian tweezers of the same power and of the same mode
        frequency (:func:`~saddlectl.quantum.heating.recoil_comparison`).
    """

    heating_rates_quanta_per_s: np.ndarray
    limited_occupations: np.ndarray
    crossover_pressure_Pa: np.ndarray
    comparison: RecoilComparison

    def variables(self) -> dict[str, tuple]:
        """The limits as dataset variables, ``{name: (dims, values, {"units": ...})}``.

        Along ``mode``: ``recoil_heating_rate_quanta_per_s`` [1/s],
        ``gas_recoil_crossover_pressure_Pa`` [Pa], ``recoil_limited_occupation``,
        ``same_frequency_power_factor``; along ``source`` (:data:`RECOIL_SOURCES`) and ``mode``:
        ``recoil_comparison_quanta_per_s`` [1/s]; along the lab ``axis`` (x, y, z):
        ``tweezer_frequency_rad_s`` [rad/s] and ``tweezer_axis_heating_rate_quanta_per_s`` [1/s].
        """
        cmp, mode = self.comparison, ("mode",)
        return {
            "recoil_heating_rate_quanta_per_s": _var(mode, self.heating_rates_quanta_per_s, "1/s"),
            "gas_recoil_crossover_pressure_Pa": _var(mode, self.crossover_pressure_Pa, "Pa",
                                                     "gas heating = photon-recoil heating"),
            "recoil_limited_occupation": _var(mode, self.limited_occupations, long_name=(
                "conditional occupation at eta = 1 without gas")),
            "recoil_comparison_quanta_per_s": _var(("source", "mode"), np.array([
                cmp.saddle_quanta_per_s, cmp.tweezer_same_power_quanta_per_s,
                cmp.tweezer_same_frequency_quanta_per_s]), "1/s", "photon-recoil heating rate"),
            "same_frequency_power_factor": _var(mode, cmp.same_frequency_power_factors, long_name=(
                "power of the same-frequency tweezer / setup power")),
            "tweezer_frequency_rad_s": _var(("axis",), cmp.tweezer_frequencies_rad_s, "rad/s",
                                            "Gaussian tweezer of the same power, at its equilibrium"),
            "tweezer_axis_heating_rate_quanta_per_s": _var(("axis",), cmp.tweezer_axis_quanta_per_s,
                                                           "1/s")}


def recoil_limits(model, modes) -> RecoilLimits:
    """The photon-recoil heating, floor and gas crossover of each normal mode of ``model``.

    The recoil force PSD is the setup's two-sided ``model.recoil_force_psd_two_sided`` [N^2 s];
    the tweezer of the comparison is ``model.tweezer()`` (the same power in a Gaussian beam) at
    its equilibrium, its frequencies from the diagonal of its rotating-frame matrix at Omega = 0.

    Parameters
    ----------
    model : TrapModel
    modes : NormalModes
        The normal modes of the rotating-frame Hamiltonian at the study's Omega.

    Returns
    -------
    RecoilLimits
    """
    recoil = model.recoil_force_psd_two_sided
    rates = mode_heating_rates(modes, recoil)
    tweezer = model.tweezer()
    a_tw, _ = tweezer.rotating_frame_matrices(0.0)
    comparison = recoil_comparison(modes, saddle_recoil_psd_N2_s=recoil,
                                   tweezer_frequencies_rad_s=np.sqrt(-np.diag(a_tw[3:, :3])),
                                   tweezer_recoil_psd_N2_s=tweezer.recoil_force_psd_two_sided)
    floor = conditional_occupations(modes, force_psd_N2_s=recoil,
                                    imprecision_psd_m2_s=sc.hbar**2 / (4.0 * recoil))
    return RecoilLimits(heating_rates_quanta_per_s=rates, limited_occupations=floor.occupations,
                        crossover_pressure_Pa=gas_recoil_crossover_pressure_Pa(model, modes, rates),
                        comparison=comparison)
