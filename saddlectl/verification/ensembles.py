"""Ensemble statistics of simulated particles, each with its statistical sigma.

The particles of a simulated ensemble are independent, so an ensemble average is the mean over
particles of a per-particle quantity (a time average, an escape time, an occupation) and its
sigma the particle-to-particle standard deviation over sqrt(n) -- which accounts for the
correlation in time of each particle's record. :func:`particle_mean` is that estimate,
:func:`binomial_fraction` the fraction of particles with a property (survival) with its binomial
sigma, :func:`sampled_rotating_states` the rotating-frame states of a sampled-controller run at
its sample instants, and :func:`per_particle_occupations` the time-averaged occupation of each
normal mode per particle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from saddlectl.frames import inverse_frame_transform

__all__ = ["ParticleMean", "SampledStates", "binomial_fraction", "particle_mean",
           "per_particle_occupations", "sampled_rotating_states"]


@dataclass(frozen=True)
class ParticleMean:
    """Mean over independent particles and its 1-sigma statistical error.

    Attributes
    ----------
    mean : ndarray or float
        Mean over particles (units of the per-particle values).
    sigma : ndarray or float
        ``std(ddof=1) / sqrt(n)`` (NaN with fewer than two particles).
    n : int
        Number of particles.
    """

    mean: np.ndarray | float
    sigma: np.ndarray | float
    n: int


def particle_mean(values, *, axis: int = 0) -> ParticleMean:
    """Mean of per-particle values along ``axis`` and its sigma (std over particles / sqrt(n)).

    Parameters
    ----------
    values : array_like
        Per-particle values (any units), particles along ``axis``.
    axis : int
        The particle axis.

    Returns
    -------
    ParticleMean
    """
    x = np.asarray(values, float)
    n = x.shape[axis]
    mean = x.mean(axis=axis)
    if n > 1:
        sigma = x.std(axis=axis, ddof=1) / math.sqrt(n)
    else:
        sigma = np.full_like(mean, np.nan) if np.ndim(mean) else math.nan
    return ParticleMean(mean=mean, sigma=sigma, n=int(n))


def binomial_fraction(flags) -> ParticleMean:
    """Fraction of particles with a property (e.g. survival) and its binomial sigma.

    ``sigma = sqrt(max(p (1 - p), 1 / n) / n)``: the binomial error, kept from zero at p = 0 or 1
    (where it would claim certainty) by the one-particle resolution 1/n.

    Parameters
    ----------
    flags : array_like of bool (n,)

    Returns
    -------
    ParticleMean
        ``mean`` the fraction p (float), ``sigma`` its error, ``n`` the particles.
    """
    f = np.asarray(flags, bool)
    n = f.size
    p = f.mean()
    return ParticleMean(mean=p, sigma=math.sqrt(max(p * (1 - p), 1.0 / n) / n), n=int(n))


@dataclass(frozen=True)
class SampledStates:
    """Lab and rotating-frame states of the surviving particles at the kept sample instants.

    Attributes
    ----------
    samples : ndarray (n_kept,)
        Sample indices k (t_k = k / fs) kept (after the warm-up).
    lab : ndarray (n_kept, n_alive, 6)
        Lab state relative to the equilibrium [m, m/s].
    rotating : ndarray (n_kept, n_alive, 6)
        The same states in the rotating frame, ``x' = T(theta_k)^-1 x`` [m, m/s].
    inverse_transforms : ndarray (n_kept, 6, 6)
        ``T(theta_k)^-1`` at the kept samples.
    alive : ndarray of bool (n_particles,)
        The particles that stayed trapped.
    """

    samples: np.ndarray
    lab: np.ndarray
    rotating: np.ndarray
    inverse_transforms: np.ndarray
    alive: np.ndarray


def sampled_rotating_states(ds, *, equilibrium_m, theta0_rad: float, omega_rad_s: float,
                            sample_rate_hz: float, warmup_s: float = 0.0) -> SampledStates:
    """The states of a run saved once per controller sample, from ``warmup_s`` on.

    Parameters
    ----------
    ds : xarray.Dataset
        A run of :func:`saddlectl.simulator.core.simulate` saved at the sample instants (the last
        saved state, after the last sample, is dropped).
    equilibrium_m : array_like (3,)
        Lab equilibrium position [m].
    theta0_rad : float
        Angle of the pattern at sample 0 [rad].
    omega_rad_s : float
        Rotation rate [rad/s].
    sample_rate_hz : float
        Controller sample rate fs [Hz].
    warmup_s : float
        Discarded initial time [s].

    Returns
    -------
    SampledStates
    """
    x = np.concatenate([ds["position"].values - np.asarray(equilibrium_m),
                        ds["velocity"].values], axis=-1)[:-1]
    ks = np.arange(x.shape[0])
    keep = ks >= round(warmup_s * sample_rate_hz)
    alive = np.asarray(ds["survived"].values, bool)
    t_inv = inverse_frame_transform(theta0_rad + omega_rad_s * ks[keep] / sample_rate_hz,
                                    omega_rad_s)
    lab = x[keep][:, alive]
    rot = np.einsum("tij,tpj->tpi", t_inv, lab)
    return SampledStates(samples=ks[keep], lab=lab, rotating=rot, inverse_transforms=t_inv,
                         alive=alive)


def per_particle_occupations(rotating, modes) -> np.ndarray:
    """Time-averaged occupation of each normal mode per particle, ``<x' W_k x'> - 1/2``.

    Parameters
    ----------
    rotating : ndarray (n_times, n_particles, 6)
        Rotating-frame states [m, m/s] (:attr:`SampledStates.rotating`).
    modes : saddlectl.quantum.normal_modes.NormalModes
        The normal modes of the rotating-frame Hamiltonian.

    Returns
    -------
    ndarray (n_particles, 3)
        Occupations (dimensionless) of the slow transverse, fast transverse and axial modes.
    """
    from saddlectl.quantum.heating import occupation_weight

    per_particle = np.empty((rotating.shape[1], 3))
    for k in range(3):
        w = occupation_weight(modes, mode_weights=np.eye(3)[k])
        per_particle[:, k] = np.einsum("tpi,ij,tpj->p", rotating, w, rotating) / rotating.shape[0] - 0.5
    return per_particle
