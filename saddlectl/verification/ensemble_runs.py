"""The ensembles of the paper's figures, one simulated ensemble per function.

Each function runs :func:`saddlectl.simulator.core.simulate` once and reduces the run to the
figures it checks, with their statistics (:mod:`saddlectl.verification.ensembles`), so that a
study sends one point per task (Fig. 5: :func:`radius_point`; Fig. 7: :func:`psd_point`; the
step-convergence study: :func:`step_observables`).
"""

from __future__ import annotations

import math

import numpy as np

from saddlectl.simulator.analysis import welch_psd
from saddlectl.simulator.core import radial_distance, simulate
from saddlectl.verification.ensembles import binomial_fraction, particle_mean

__all__ = ["OBSERVABLES", "psd_point", "radius_point", "step_observables", "step_point"]

#: the observables of :func:`step_observables`, in order
OBSERVABLES = ("survival", "escape_time_s", "r2_m2", "peak_hz")


def radius_point(model, *, omega_rad_s: float, plant: str, n_particles: int, duration_s: float,
                 dt_s: float | str, average_last_s: float, save_every: int,
                 seed: int) -> tuple[float, float, float]:
    """Mean radial position of the survivors over the last window, the survival fraction, the step.

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Rotation rate [rad/s].
    plant : {"full", "linear"}
    n_particles : int
    duration_s, average_last_s : float
        Simulated time and averaging window at the end [s].
    dt_s : float or "auto"
        Integrator step [s] (``"auto"``: the simulator's accuracy-chosen step).
    save_every : int
        Saved state every n-th step.
    seed : int

    Returns
    -------
    mean_radius_m : float
        ``<sqrt(x^2 + y^2)>`` over the window and the survivors [m] (NaN without survivors).
    survival_fraction : float
    dt_s : float
        The integrator step the simulator used [s].
    """
    ds = simulate(model, omega=omega_rad_s, duration_s=duration_s, dt_s=dt_s,
                  n_particles=n_particles, seed=seed, plant=plant, save_every=save_every)
    window = radial_distance(ds).sel(time=slice(duration_s - average_last_s, None))
    survived = ds["survived"].values
    mean_radius = math.nan
    if survived.any():
        mean_radius = float(window.isel(particle=np.nonzero(survived)[0]).mean())
    return mean_radius, float(survived.mean()), float(ds.attrs["dt_s"])


def psd_point(model, *, omega_rad_s: float, plant: str, n_particles: int, duration_s: float,
              discard_s: float, dt_s: float, save_every: int, axis: str, nperseg: int,
              seed: int) -> tuple[float, np.ndarray | None, np.ndarray | None]:
    """Survival fraction and ensemble-averaged one-sided lab PSD of one axis [m^2/Hz].

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Rotation rate [rad/s].
    plant : {"full", "linear"}
    n_particles : int
    duration_s, discard_s, dt_s : float
        Simulated time, initial transient dropped and integrator step [s].
    save_every : int
        Sampling: every n-th step.
    axis : {"x", "y", "z"}
    nperseg : int
        Welch segment length (samples).
    seed : int

    Returns
    -------
    survival_fraction : float
    frequency_hz : ndarray (nperseg // 2 + 1,) or None
        The Welch frequencies [Hz]; None without survivors.
    psd_m2_per_hz : ndarray (nperseg // 2 + 1,) or None
        The Welch PSD of the survivors (:func:`saddlectl.simulator.analysis.welch_psd`); None
        without survivors.
    """
    ds = simulate(model, omega=omega_rad_s, duration_s=duration_s, dt_s=dt_s,
                  n_particles=n_particles, plant=plant, seed=seed, save_every=save_every)
    survival = float(ds["survived"].mean())
    if survival <= 0:
        return survival, None, None
    freqs, psd = welch_psd(ds.sel(time=slice(discard_s, None)), axis, nperseg)
    return survival, freqs, psd


def step_observables(ds, equilibrium) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The step-convergence observables of one run, with their sigma and the per-particle values.

    Parameters
    ----------
    ds : xarray.Dataset
        A run of :func:`saddlectl.simulator.core.simulate`.
    equilibrium : array_like (>= 3,)
        Lab equilibrium state; its position [m] is subtracted.

    Returns
    -------
    values, sigmas : ndarray (4,)
        :data:`OBSERVABLES`: survival fraction (binomial sigma), mean escape time of the escaped
        particles [s], time-averaged ``<x^2 + y^2>`` over the second half of the survivors [m^2]
        (sigma: spread over particles / sqrt(n)) and, for a fully trapped ensemble, the frequency
        of the highest peak of the lab x PSD above 10 kHz [Hz] (sigma: the bin); NaN where not
        defined.
    per_particle : ndarray (2, n_particles)
        Escape time [s] (NaN if it survived) and time-averaged r^2 [m^2] (NaN if it escaped).
    """
    n = ds.sizes["particle"]
    survived = ds["survived"].values
    values = np.full(4, np.nan)
    sigmas = np.full(4, np.nan)
    fraction = binomial_fraction(survived)
    values[0], sigmas[0] = fraction.mean, fraction.sigma
    per = np.full((2, n), np.nan)
    per[0] = ds["escape_time"].values
    escaped = ds["escape_time"].values[~survived]
    if escaped.size >= 2:
        escape = particle_mean(escaped)
        values[1], sigmas[1] = escape.mean, escape.sigma
    if survived.sum() >= 2:
        half = ds.sizes["time"] // 2
        pos = ds["position"].values[half:, survived] - np.asarray(equilibrium[:3])
        per_particle = (pos[..., 0] ** 2 + pos[..., 1] ** 2).mean(axis=0)
        per[1, survived] = per_particle
        r2 = particle_mean(per_particle)
        values[2], sigmas[2] = r2.mean, r2.sigma
        if fraction.mean == 1.0:
            freqs, psd = welch_psd(ds.isel(time=slice(half, None)), "x",
                                   nperseg=min(4096, ds.sizes["time"] - half))
            band = freqs > 1e4
            values[3] = freqs[band][np.argmax(psd[band])]
            sigmas[3] = freqs[1] - freqs[0]  # the bin
    return values, sigmas, per


def step_point(model, *, omega_rad_s: float, dt_s: float, duration_s: float, n_particles: int,
               plant: str, save_every: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One ensemble of the step-convergence study: :func:`step_observables` of a run at ``dt_s``.

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Rotation rate [rad/s].
    dt_s, duration_s : float
        Integrator step and simulated time [s].
    n_particles : int
    plant : {"full", "linear"}
    save_every : int
        Saved state every n-th step.
    seed : int
        The same seed at every step of one regime: paired comparisons.

    Returns
    -------
    tuple
        As :func:`step_observables`.
    """
    ds = simulate(model, omega=omega_rad_s, duration_s=duration_s, dt_s=dt_s,
                  n_particles=n_particles, seed=seed, plant=plant, save_every=save_every)
    return step_observables(ds, model.equilibrium_state)
