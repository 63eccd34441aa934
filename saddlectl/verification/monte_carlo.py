"""The Monte Carlo point: one simulated ensemble reduced to survival, centring and lab variances.

:func:`monte_carlo_point` runs the nonlinear stochastic simulator
(:func:`saddlectl.simulator.core.simulate`) once and reduces the run to what the stability and
noise checks compare with their predictions, each with its statistics
(:mod:`saddlectl.verification.ensembles`): the fraction of particles still trapped, the fraction
near the equilibrium at the end (what linear stability of the equilibrium predicts; a particle can
also stay bounded off-centre by nonlinear forces), and the lab-frame position variances about the
equilibrium (per-particle time averages after a settling time, averaged over the survivors, with
their spread / sqrt(n) as sigma: the samples of one particle are correlated in time, the particles
are not). The stability map's check, the lens check and the noise-tolerance check all use it.

:func:`periodic_state_check` is the check of a periodic linearisation's stationary state: an
ensemble started in the predicted state (:func:`~saddlectl.linalg.gaussian_samples`) and its
time-averaged variances against the periodic Lyapunov solution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from saddlectl.errors import ConfigError
from saddlectl.linalg.gaussian_samples import gaussian_samples
from saddlectl.simulator.core import simulate
from saddlectl.stability.noise_response import periodic_stationary_covariance
from saddlectl.verification.ensembles import particle_mean

__all__ = ["MonteCarloCheck", "PeriodicStateCheck", "monte_carlo_point", "periodic_state_check"]


@dataclass(frozen=True)
class MonteCarloCheck:
    """One simulated ensemble, reduced (the result of :func:`monte_carlo_point`).

    Attributes
    ----------
    survival_fraction : float
        Particles still within the simulator's escape radius at the end [1].
    center_fraction : float
        Particles within ``center_radius_m`` of the equilibrium at the end [1] (NaN when no radius
        was given).
    variance_m2 : ndarray (3,)
        Lab-frame <(r_i - r_eq,i)^2> [m^2]: per-particle time averages over the saved states from
        ``settle_s`` on, averaged over the survivors (NaN with fewer than two).
    sigma_m2 : ndarray (3,)
        1-sigma statistical error of ``variance_m2`` [m^2] (spread of the per-particle averages /
        sqrt(survivors); NaN with fewer than two).
    n_survived : int
        Number of survivors.
    """

    survival_fraction: float
    center_fraction: float
    variance_m2: np.ndarray
    sigma_m2: np.ndarray
    n_survived: int


def monte_carlo_point(model, *, omega, duration_s: float, dt_s: float, n_particles: int, seed: int,
                      plant: str = "full", save_every: int | None = None, settle_s: float = 0.0,
                      initial=None, ellipticity: float | None = None, technical_noise=True,
                      surrogate=None, center_radius_m: float | None = None) -> MonteCarloCheck:
    """Simulate one ensemble and reduce it to survival, centring and lab position variances.

    Parameters
    ----------
    model : TrapModel
        The plant.
    omega : float or Drive
        Rotation rate [rad/s] or the whole drive (:class:`~saddlectl.drive.Drive`).
    duration_s, dt_s : float
        Simulated time and integrator step [s].
    n_particles, seed : int
        Ensemble size and root seed (see :func:`~saddlectl.simulator.core.simulate`).
    plant : {"full", "linear"}
    save_every : int, optional
        Steps between saved states; default: the start and the end only.
    settle_s : float
        Saved states from this time [s] on enter the variances.
    initial : ndarray (n_particles, 6), optional
        Lab-frame initial states [m, m/s]; default the simulator's thermal start.
    ellipticity : float, optional
        Lab-fixed ellipticity of the pattern (default the model's).
    technical_noise : bool or TechnicalNoise
        As for :func:`~saddlectl.simulator.core.simulate` (True: the setup's).
    surrogate : ForceSurrogate, optional
        The polynomial force surrogate of a vectorial field.
    center_radius_m : float, optional
        "At the centre": final distance from the equilibrium below this [m].

    Returns
    -------
    MonteCarloCheck

    Raises
    ------
    ConfigError
        ``settle_s`` outside [0, ``duration_s``) or a non-positive ``center_radius_m`` (and what
        :func:`~saddlectl.simulator.core.simulate` refuses).
    """
    if not 0 <= settle_s < duration_s:
        raise ConfigError(f"settle_s: got {settle_s!r}, expected a time in [0, duration_s = "
                          f"{duration_s!r}) s")
    if center_radius_m is not None and not center_radius_m > 0:
        raise ConfigError(f"center_radius_m: got {center_radius_m!r}, expected a radius > 0 m")
    if save_every is None:
        save_every = max(1, round(duration_s / dt_s))
    ds = simulate(model, omega=omega, duration_s=duration_s, dt_s=dt_s, n_particles=n_particles,
                  seed=seed, plant=plant, save_every=save_every, initial=initial,
                  ellipticity=ellipticity, technical_noise=technical_noise, surrogate=surrogate)
    equilibrium = model.equilibrium_state[:3]
    survived = np.asarray(ds["survived"].values, bool)
    center = math.nan
    if center_radius_m is not None:
        distance = np.sqrt(np.sum((ds["position"].values[-1] - equilibrium) ** 2, axis=1))
        with np.errstate(invalid="ignore"):  # NaN for escaped particles
            center = float(np.mean(np.where(np.isfinite(distance), distance < center_radius_m, False)))
    variance, sigma = np.full(3, math.nan), np.full(3, math.nan)
    if survived.sum() >= 2:
        late = ds["time"].values >= settle_s
        d = ds["position"].values[late][:, survived] - equilibrium
        estimate = particle_mean(np.mean(d**2, axis=0))  # (particle, axis) time averages
        variance, sigma = estimate.mean, estimate.sigma
    return MonteCarloCheck(survival_fraction=float(np.mean(survived)), center_fraction=center,
                           variance_m2=variance, sigma_m2=sigma, n_survived=int(survived.sum()))


@dataclass(frozen=True)
class PeriodicStateCheck:
    """The periodic stationary state of the linearisation against an ensemble on the plant.

    Attributes
    ----------
    predicted_variance_m2 : ndarray (3,)
        Lab-frame position variances of the period-averaged predicted covariance [m^2].
    predicted_growth_per_s : float
        Mean-square growth rate of the periodic linearisation [1/s] (< 0: a stationary state).
    simulated : MonteCarloCheck
        The ensemble, started in the predicted state at theta = 0 (unstable: the thermal start),
        variances averaged over the whole run.
    """

    predicted_variance_m2: np.ndarray
    predicted_growth_per_s: float
    simulated: MonteCarloCheck


def periodic_state_check(model, omega_rad_s: float, *, n_particles: int, duration_s: float,
                         dt_s: float, save_every: int, seed: int, surrogate=None) -> PeriodicStateCheck:
    """Start an ensemble in the predicted periodic state and compare its variances with the prediction.

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Rotation rate [rad/s].
    n_particles, save_every, seed : int
        Ensemble size, steps between saved states, root seed (the initial states are drawn from
        ``numpy.random.default_rng(seed)``; the simulator spawns its own streams from ``seed``).
    duration_s, dt_s : float
        Simulated time and integrator step [s].
    surrogate : ForceSurrogate, optional
        The force surrogate of a vectorial field.

    Returns
    -------
    PeriodicStateCheck
        Prediction (:func:`~saddlectl.stability.noise_response.periodic_stationary_covariance`)
        and the simulated ensemble (:func:`monte_carlo_point`).
    """
    mean, start, growth = periodic_stationary_covariance(model, omega_rad_s)
    initial = None  # unstable: the default thermal start
    if np.all(np.isfinite(start)):
        initial = gaussian_samples(start, n_particles, seed=np.random.default_rng(seed),
                                   mean=model.equilibrium_state)
    simulated = monte_carlo_point(model, omega=omega_rad_s, duration_s=duration_s, dt_s=dt_s,
                                  n_particles=n_particles, seed=seed, save_every=save_every,
                                  initial=initial, surrogate=surrogate)
    return PeriodicStateCheck(predicted_variance_m2=np.diag(mean)[:3].copy(),
                              predicted_growth_per_s=float(growth), simulated=simulated)
