"""The baselines an expansion protocol is compared with: free expansion and a lowered tweezer.

* free expansion: the light switched off at t = 0, gas damping and gas noise only; xi grows
  linearly in t once t exceeds the inverse frequency;
* :class:`LoweredTweezer`: a Gaussian tweezer whose frequencies are lowered as fast as the slew
  allows (d omega / dt = slew) to ``final_ratio`` of their initial values and held, starting with
  the saddle state's reduced purity on each axis (recoil noise scaled with the power, ~omega^2).

Each gives its Gaussian propagation (:func:`~saddlectl.protocols.coherence.propagate_coherence`)
and its exact coherence function at T with a non-Gaussian decoherence function
(:func:`~saddlectl.protocols.coherence_function.exact_coherence`); :class:`FreeExpansionPrediction`
and :class:`TweezerPrediction` (:func:`same_power_tweezer`) hold them with their noise for
:func:`~saddlectl.protocols.comparison.coherence_figures`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.constants as sc

from saddlectl.linear.gaussian import free_jacobian, oscillator_jacobian, velocity_noise
from saddlectl.protocols.coherence import (
    CoherencePropagation,
    axis_occupations,
    lowered_frequency_ratio,
    propagate_coherence,
)
from saddlectl.protocols.coherence_function import CoherenceFunction, exact_coherence


def _free_rate(duration_s: float) -> float:
    return 1.0 / max(float(duration_s), 1e-12)


def free_expansion(times_s, covariance0: np.ndarray, *, mass_kg: float, damping_rate_per_s: float,
                   gas_noise: np.ndarray) -> CoherencePropagation:
    """Gaussian propagation of free flight from t = 0 (light off): gas damping and noise Q [m^2/s^3].

    Parameters
    ----------
    times_s : sequence of floats
        Output times [s] from 0.
    covariance0 : ndarray (6, 6)
        Lab covariance at t = 0 [m^2, m^2/s, m^2/s^2].
    mass_kg, damping_rate_per_s : float
        Particle mass [kg] and gas damping rate [1/s].
    gas_noise : ndarray (6, 6)
        Q of the gas noise [m^2/s^3] (zeros: none).
    """
    return propagate_coherence(lambda t: free_jacobian(damping_rate_per_s), times_s, covariance0,
                               mass_kg=mass_kg, noise=gas_noise,
                               fastest_rate_rad_s=_free_rate(np.max(times_s)))


def free_expansion_exact(duration_s: float, covariance0: np.ndarray, *, mass_kg: float,
                         damping_rate_per_s: float, decoherence: Callable, axis: int) -> CoherenceFunction:
    """:class:`CoherenceFunction` at T [s] of free flight with the decoherence function Gamma(Delta)
    [1/s] of separations (..., 3) [m] (arguments as :func:`free_expansion`; ``axis`` 0, 1, 2)."""
    return exact_coherence(lambda t: free_jacobian(damping_rate_per_s), covariance0,
                           duration_s=duration_s, mass_kg=mass_kg, gaussian_noise=np.zeros((6, 6)),
                           decoherence=decoherence, axis=axis,
                           fastest_rate_rad_s=_free_rate(duration_s))


@dataclass(frozen=True)
class LoweredTweezer:
    """A Gaussian tweezer lowered at a slew limit, started with a saddle state's per-axis purity.

    Attributes
    ----------
    frequencies_rad_s : ndarray (3,)
        Initial frequencies along lab x, y, z [rad/s].
    final_ratio : float
        Frequency at the end / at the start (dimensionless).
    rate_per_s : float
        Slew limit / the fastest frequency [1/s]: r(t) = max(1 - rate t, final_ratio).
    initial_occupation : ndarray (3,)
        Thermal occupation per axis with the saddle state's reduced purity.
    covariance0 : ndarray (6, 6)
        The thermal start [m^2, m^2/s^2].
    mass_kg, damping_rate_per_s : float
    """

    frequencies_rad_s: np.ndarray
    final_ratio: float
    rate_per_s: float
    initial_occupation: np.ndarray
    covariance0: np.ndarray
    mass_kg: float
    damping_rate_per_s: float

    @classmethod
    def from_saddle_state(cls, saddle_covariance0: np.ndarray, *, frequencies_rad_s, mass_kg: float,
                          damping_rate_per_s: float, slew_limit_rad_s2: float,
                          final_ratio: float) -> LoweredTweezer:
        """The tweezer whose axes start with the reduced purity of the saddle's lab covariance.

        Parameters
        ----------
        saddle_covariance0 : ndarray (6, 6)
            The saddle state at t = 0 (lab frame).
        frequencies_rad_s : sequence of 3 floats
            The tweezer's frequencies [rad/s].
        mass_kg, damping_rate_per_s : float
            Mass [kg], gas damping [1/s].
        slew_limit_rad_s2 : float
            |d omega / dt| [rad/s^2].
        final_ratio : float
            Frequency at the end / at the start, in (0, 1].
        """
        w0 = np.asarray(frequencies_rad_s, float)
        occupation = axis_occupations(saddle_covariance0, mass_kg=mass_kg)
        p0 = np.diag(np.concatenate([(2 * occupation + 1) * sc.hbar / (2 * mass_kg * w0),
                                     (2 * occupation + 1) * sc.hbar * w0 / (2 * mass_kg)]))
        return cls(w0, float(final_ratio), slew_limit_rad_s2 / float(np.max(w0)), occupation, p0,
                   float(mass_kg), float(damping_rate_per_s))

    @property
    def ramp_time_s(self) -> float:
        """Time [s] the frequencies take to reach ``final_ratio``."""
        return (1 - self.final_ratio) / self.rate_per_s

    def ratio(self, t: float) -> float:
        """Frequency ratio r(t) at time t [s] (dimensionless)."""
        return float(lowered_frequency_ratio(t, final_ratio=self.final_ratio, rate_per_s=self.rate_per_s))

    def jacobian(self, t: float) -> np.ndarray:
        """A(t) [1/s, 1/s^2] of the lowered tweezer."""
        return oscillator_jacobian(self.frequencies_rad_s * self.ratio(t), self.damping_rate_per_s)

    def coherence(self, times_s, *, gas_psd_N2_s, recoil_psd_N2_s) -> CoherencePropagation:
        """Gaussian propagation with gas and recoil force noise (two-sided PSDs [N^2 s] per axis;
        the recoil scaled with the power, r(t)^2)."""
        gas, recoil, m = np.asarray(gas_psd_N2_s, float), np.asarray(recoil_psd_N2_s, float), self.mass_kg
        return propagate_coherence(
            self.jacobian, times_s, self.covariance0, mass_kg=m,
            noise=lambda t: velocity_noise(gas + recoil * self.ratio(t) ** 2, m),
            fastest_rate_rad_s=float(np.max(self.frequencies_rad_s)))

    def exact_coherence(self, duration_s: float, *, recoil_psd_N2_s, decoherence: Callable,
                        axis: int) -> CoherenceFunction:
        """:class:`CoherenceFunction` at T [s]: recoil Gaussian, the gas through ``decoherence``."""
        recoil, m = np.asarray(recoil_psd_N2_s, float), self.mass_kg
        return exact_coherence(self.jacobian, self.covariance0, duration_s=duration_s, mass_kg=m,
                               gaussian_noise=lambda t: velocity_noise(recoil * self.ratio(t) ** 2, m),
                               decoherence=decoherence, axis=axis,
                               fastest_rate_rad_s=float(np.max(self.frequencies_rad_s)))


@dataclass(frozen=True)
class FreeExpansionPrediction:
    """Free expansion as an :class:`~saddlectl.protocols.comparison.ExpansionPrediction` (no recoil).

    Attributes
    ----------
    covariance0 : ndarray (6, 6)
        Lab covariance at t = 0.
    mass_kg, damping_rate_per_s : float
        Particle mass [kg] and gas damping rate [1/s].
    gas_noise : ndarray (6, 6)
        Q of the gas noise [m^2/s^3] (the Gaussian curves).
    decoherence : callable
        Gamma(Delta) [1/s] of the gas as collisions (the exact coherence function).
    duration_s : float
        T [s].
    axis : int
        Lab axis of the coherence function.
    """

    covariance0: np.ndarray
    mass_kg: float
    damping_rate_per_s: float
    gas_noise: np.ndarray
    decoherence: Callable
    duration_s: float
    axis: int
    has_recoil = False

    def curves(self, times_s, *, gas: bool = True, recoil: bool = True) -> CoherencePropagation:
        """:func:`free_expansion` with the gas noise (``gas``); there is no recoil."""
        return free_expansion(times_s, self.covariance0, mass_kg=self.mass_kg,
                              damping_rate_per_s=self.damping_rate_per_s, gas_noise=self.gas_noise * gas)

    def exact(self, *, recoil: bool = True) -> CoherenceFunction:
        """:func:`free_expansion_exact` at T (the same with and without ``recoil``)."""
        return free_expansion_exact(self.duration_s, self.covariance0, mass_kg=self.mass_kg,
                                    damping_rate_per_s=self.damping_rate_per_s,
                                    decoherence=self.decoherence, axis=self.axis)


@dataclass(frozen=True)
class TweezerPrediction:
    """A :class:`LoweredTweezer` with its force noise as an
    :class:`~saddlectl.protocols.comparison.ExpansionPrediction`.

    Attributes
    ----------
    tweezer : LoweredTweezer
    gas_psd_N2_s, recoil_psd_N2_s : ndarray (3,)
        Two-sided force PSDs [N^2 s] per lab axis (the recoil at the initial power).
    decoherence : callable
        Gamma(Delta) [1/s] of the gas as collisions.
    duration_s : float
        T [s].
    axis : int
        Lab axis of the coherence function.
    """

    tweezer: LoweredTweezer
    gas_psd_N2_s: np.ndarray
    recoil_psd_N2_s: np.ndarray
    decoherence: Callable
    duration_s: float
    axis: int
    has_recoil = True

    def curves(self, times_s, *, gas: bool = True, recoil: bool = True) -> CoherencePropagation:
        """:meth:`LoweredTweezer.coherence` with the chosen force noises."""
        return self.tweezer.coherence(times_s, gas_psd_N2_s=self.gas_psd_N2_s * gas,
                                      recoil_psd_N2_s=self.recoil_psd_N2_s * recoil)

    def exact(self, *, recoil: bool = True) -> CoherenceFunction:
        """:meth:`LoweredTweezer.exact_coherence` at T, with or without the recoil."""
        return self.tweezer.exact_coherence(
            self.duration_s, recoil_psd_N2_s=self.recoil_psd_N2_s if recoil else np.zeros(3),
            decoherence=self.decoherence, axis=self.axis)


def same_power_tweezer(model, saddle_covariance0: np.ndarray, *, slew_limit_rad_s2: float,
                       final_ratio: float, decoherence: Callable, duration_s: float,
                       axis: int) -> TweezerPrediction:
    """The Gaussian tweezer of the saddle's power (:meth:`~saddlectl.model.TrapModel.tweezer`),
    lowered from the saddle state (:meth:`LoweredTweezer.from_saddle_state`), with its gas and
    recoil force noise (no recoil without ``forces.photon_recoil``).

    Parameters
    ----------
    model : TrapModel
        The saddle's setup.
    saddle_covariance0 : ndarray (6, 6)
        The saddle state at t = 0 (lab frame).
    slew_limit_rad_s2, final_ratio : float
        See :meth:`LoweredTweezer.from_saddle_state`.
    decoherence : callable
        Gamma(Delta) [1/s] of the gas as collisions.
    duration_s : float
        T [s].
    axis : int
        Lab axis of the coherence function.
    """
    tweezer = LoweredTweezer.from_saddle_state(
        saddle_covariance0, frequencies_rad_s=model.gaussian_tweezer_frequencies_rad_s,
        mass_kg=model.mass_kg, damping_rate_per_s=model.damping_rate_per_s,
        slew_limit_rad_s2=slew_limit_rad_s2, final_ratio=final_ratio)
    recoil = (model.tweezer().recoil_force_psd_two_sided if model.setup.forces.photon_recoil
              else np.zeros(3))
    return TweezerPrediction(tweezer, np.asarray(model.gas_force_psd_two_sided, float),
                             np.asarray(recoil, float), decoherence, float(duration_s), int(axis))
