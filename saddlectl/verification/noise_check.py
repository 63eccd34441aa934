"""The simulator check of a noise tolerance: one white source at a time, its predicted stationary state.

The check of :mod:`saddlectl.stability.tolerance` on the plant runs the simulator with white noise
of one source (relative intensity, rotation phase or pointing) at a fraction of the level that
matters (:func:`check_levels`) and compares the stationary lab-frame position variances with
the prediction of the linearised trap (:func:`noise_check_case`); each run is a task
(:class:`StationaryNoiseRun`, :func:`stationary_variances`) of
:func:`saddlectl.verification.monte_carlo.monte_carlo_point`, started in the predicted state.

White phase noise up to the simulator's 1/(2 dt) would have the step-dependent variance
S / (2 dt): the phase noise of the check is white up to :func:`phase_band_edge_hz` only (2.5 x
the highest transition frequency) and predicted by the second-order coloured-noise result with
that band (:func:`saddlectl.stability.coloured_noise.coloured_response`); RIN and pointing by the
exact white response (:func:`saddlectl.stability.noise_response.white_response`). PSDs are
one-sided per Hz.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from saddlectl.errors import ConfigError
from saddlectl.linalg.gaussian_samples import gaussian_samples
from saddlectl.physics.technical_noise import Spectrum, TechnicalNoise
from saddlectl.quantum.normal_modes import normal_modes
from saddlectl.stability import coloured_noise as cn
from saddlectl.stability import noise_model as nm
from saddlectl.stability import noise_response as nr
from saddlectl.verification.monte_carlo import monte_carlo_point

__all__ = ["UNITS", "NoiseCheckCase", "StationaryNoiseRun", "check_levels", "noise_check_case",
           "noise_check_runs", "phase_band_edge_hz", "stationary_variances"]

#: one-sided PSD units of the sources
UNITS = {"relative_intensity": "1/Hz", "rotation_phase": "rad^2/Hz", "pointing": "m^2/Hz"}
#: lowest frequency of the band-limited phase noise of the check [Hz]
PHASE_BAND_LOW_HZ = 1e3


def check_levels(model, omega_rad_s: float, white: dict, *, fraction: float) -> dict[str, float]:
    """White levels of the check: a fraction of the level that matters for each source.

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Rotation rate [rad/s].
    white : dict of str to WhiteTolerance
        :func:`saddlectl.stability.tolerance.white_tolerances` (their ``ms_limit``).
    fraction : float
        In (0, 1).

    Returns
    -------
    dict of str to float
        One-sided PSD per source (units :data:`UNITS`): ``fraction`` of the mean-square
        stability limit for RIN and phase, of the pointing level that doubles the transverse
        position variance for pointing.
    """
    if not 0 < fraction < 1:
        raise ConfigError(f"fraction: got {fraction!r}, expected a number in (0, 1)")
    base = nr.white_response(model, omega_rad_s, nm.NoiseLevels()).position_variance_m2[0]
    probe = 1e-24
    added = nr.white_response(model, omega_rad_s,
                              nm.NoiseLevels.only("pointing", probe)).position_variance_m2[0]
    return {"relative_intensity": fraction * white["relative_intensity"].ms_limit,
            "rotation_phase": fraction * white["rotation_phase"].ms_limit,
            "pointing": fraction * base * probe / (added - base)}


def phase_band_edge_hz(model, omega_rad_s: float) -> float:
    """Upper edge of the check's phase noise [Hz]: 2.5 x the highest transition frequency (2 nu_max)."""
    return 2.5 * 2.0 * float(np.max(normal_modes(model, omega_rad_s).frequencies_hz))


@dataclass(frozen=True)
class NoiseCheckCase:
    """One source of the check and its prediction (the result of :func:`noise_check_case`).

    Attributes
    ----------
    source : str
        One of :data:`saddlectl.stability.noise_model.SOURCES`.
    level : float
        White one-sided PSD (units :data:`UNITS`).
    channels : dict of str to Spectrum
        The technical noise of the run (``pointing_x`` and ``pointing_y`` for pointing).
    predicted_variance_m2 : ndarray (3,)
        Predicted stationary lab-frame position variances [m^2].
    covariance_lab_t0 : ndarray (6, 6)
        Predicted stationary lab-frame covariance at phase 0 of the drive [m^2, m^2/s^2]: the start.
    """

    source: str
    level: float
    channels: dict
    predicted_variance_m2: np.ndarray
    covariance_lab_t0: np.ndarray


def noise_check_case(model, omega_rad_s: float, source: str, level: float, *,
                     phase_band_edge: float) -> NoiseCheckCase:
    """The noise of one source's check and its predicted stationary state.

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Rotation rate [rad/s].
    source : str
        ``relative_intensity``, ``rotation_phase`` or ``pointing``.
    level : float
        White one-sided PSD (units :data:`UNITS`).
    phase_band_edge : float
        Upper edge of the phase noise [Hz] (:func:`phase_band_edge_hz`).

    Returns
    -------
    NoiseCheckCase

    Raises
    ------
    ConfigError
        An unknown source.
    """
    if source not in UNITS:
        raise ConfigError(f"source: got {source!r}, expected one of {', '.join(UNITS)}")
    if source == "rotation_phase":
        spectrum = Spectrum(unit=UNITS[source], level=level, band_hz=(PHASE_BAND_LOW_HZ, phase_band_edge))
        response = cn.coloured_response(model, omega_rad_s, {source: spectrum})
    else:
        spectrum = Spectrum(unit=UNITS[source], level=level)
        response = nr.white_response(model, omega_rad_s, nm.NoiseLevels.only(source, level))
    channels = ({"pointing_x": spectrum, "pointing_y": spectrum} if source == "pointing"
                else {source: spectrum})
    return NoiseCheckCase(source=source, level=level, channels=channels,
                          predicted_variance_m2=np.asarray(response.position_variance_m2),
                          covariance_lab_t0=np.asarray(response.covariance_lab_t0))


@dataclass(frozen=True)
class StationaryNoiseRun:
    """One run of the check (payload of :func:`stationary_variances`).

    Attributes
    ----------
    model : TrapModel
        The plant.
    omega_rad_s : float
        Rotation rate [rad/s].
    duration_s, dt_s : float
        Simulated time and integrator step [s].
    settle_s : float
        Snapshots from this time [s] on are averaged.
    save_every : int
        Steps between snapshots.
    n_particles, seed, plant
        See :func:`saddlectl.simulator.simulate`.
    initial : numpy.ndarray
        (n_particles, 6) lab states at t = 0 [m, m/s].
    channels : dict of str to Spectrum
        The technical noise of the run (:class:`~saddlectl.physics.technical_noise.TechnicalNoise`).
    """

    model: Any
    omega_rad_s: float
    duration_s: float
    dt_s: float
    settle_s: float
    save_every: int
    n_particles: int
    seed: int
    plant: str
    initial: np.ndarray
    channels: dict


def stationary_variances(run: StationaryNoiseRun) -> dict:
    """Stationary lab-frame position variances of an ensemble under white noise (a task function).

    Returns
    -------
    dict
        ``survival_fraction`` [1]; ``variance_m2`` (3,) [m^2], the per-particle time averages of
        (r - r_eq)^2 after ``settle_s`` averaged over the particles that survived, and
        ``sigma_m2`` (3,) [m^2], their spread / sqrt(count) (both NaN with fewer than two):
        :func:`saddlectl.verification.monte_carlo.monte_carlo_point`.
    """
    check = monte_carlo_point(run.model, omega=run.omega_rad_s, duration_s=run.duration_s,
                              dt_s=run.dt_s, n_particles=run.n_particles, seed=run.seed,
                              plant=run.plant, save_every=run.save_every, settle_s=run.settle_s,
                              initial=run.initial, technical_noise=TechnicalNoise(spectra=run.channels))
    return {"survival_fraction": check.survival_fraction, "variance_m2": check.variance_m2,
            "sigma_m2": check.sigma_m2}


def noise_check_runs(model, omega_rad_s: float, levels: dict[str, float], *, plants, n_particles: int,
                     duration_s: float, dt_s: float, settle_s: float, save_every: int,
                     seed_sequence: np.random.SeedSequence) -> tuple[dict, np.ndarray]:
    """The runs of the check, one per (plant, source), each started in its predicted state.

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Rotation rate [rad/s].
    levels : dict of str to float
        White one-sided PSD per source (:func:`check_levels`).
    plants : sequence of {"linear", "full"}
    n_particles, save_every : int
    duration_s, dt_s, settle_s : float
        Simulated time, integrator step, start of the averaging [s].
    seed_sequence : numpy.random.SeedSequence
        Spawns one child per run (index ``i_plant * n_sources + j_source``: its simulator seed) and
        one more whose successive spawns draw the initial states
        (:func:`~saddlectl.linalg.gaussian_samples`).

    Returns
    -------
    runs : dict of str to StationaryNoiseRun
        Keyed ``plant_check/<plant>/<source>``, source by source (every plant of a source).
    predicted_variance_m2 : ndarray (n_sources, 3)
        Each source's predicted stationary lab-frame position variances [m^2].
    """
    sources, plants = list(nm.SOURCES), list(plants)
    edge = phase_band_edge_hz(model, omega_rad_s)
    children = seed_sequence.spawn(len(sources) * len(plants) + 1)
    predicted = np.empty((len(sources), 3))
    runs = {}
    for j, source in enumerate(sources):
        for i, plant in enumerate(plants):
            case = noise_check_case(model, omega_rad_s, source, levels[source], phase_band_edge=edge)
            predicted[j] = case.predicted_variance_m2
            initial = gaussian_samples(case.covariance_lab_t0, n_particles,
                                       seed=children[-1].spawn(1)[0], mean=model.equilibrium_state)
            seed = int(children[i * len(sources) + j].generate_state(1)[0] % (2**31))
            runs[f"plant_check/{plant}/{source}"] = StationaryNoiseRun(
                model, omega_rad_s, duration_s, dt_s, settle_s, save_every, n_particles, seed, plant,
                initial, case.channels)
    return runs, predicted
