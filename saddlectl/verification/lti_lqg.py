"""Check of a rotating-frame LTI LQG design on the plant (the paper's Fig. 9).

:func:`check_lti_lqg` runs the design in
:class:`~saddlectl.control.lqg.RotatingLqgController` on the simulator, feedback switched on at
``feedback_on_s``, and compares the stationary ensemble (whole half-turns from
``stationary_after_s`` on, :func:`whole_turns`) with the linear prediction: rotating-frame position
variances, normal-mode occupations and lab-frame kinetic temperatures
(:func:`lab_kinetic_temperature`); :func:`predicted_covariance` is the prediction with the
setup's white technical noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import constants as sc

from saddlectl.control.lqg import RotatingLqgController
from saddlectl.frames import frame_transform
from saddlectl.quantum.normal_modes import normal_modes
from saddlectl.simulator.core import simulate, to_rotating_frame
from saddlectl.stability.noise_model import NoiseLevels
from saddlectl.stability.noise_response import closed_loop_response

__all__ = ["LtiLqgCheck", "check_lti_lqg", "lab_kinetic_temperature", "predicted_covariance",
           "whole_turns"]


def whole_turns(times_s: np.ndarray, start_s: float, omega_rad_s: float) -> np.ndarray:
    """Mask of the saved times from ``start_s`` on, cut to a whole number of half-turns pi/Omega.

    The lab-frame statistics of the trapped state repeat with the pattern (period pi/Omega):
    averages over whole periods are the turn averages the linear prediction gives.

    Parameters
    ----------
    times_s : ndarray
        Saved times [s], increasing.
    start_s : float
        First time kept [s].
    omega_rad_s : float
        Rotation rate [rad/s].

    Returns
    -------
    ndarray of bool
    """
    period = np.pi / abs(omega_rad_s)
    span = times_s[-1] - start_s
    end = start_s + period * np.floor(span / period + 1e-9) if span >= period else times_s[-1]
    return (times_s >= start_s) & (times_s <= end + 1e-12 * period)


def lab_kinetic_temperature(model, covariance: np.ndarray, omega_rad_s: float,
                            *, n_angles: int = 64) -> np.ndarray:
    """Lab-frame kinetic temperatures ``m <v_i^2> / k_B`` [K] (x, y, z), averaged over a turn.

    ``covariance`` is the stationary covariance of the rotating-frame state ``x' = (r', v')``
    [m^2, m^2/s^2]; the lab state at angle theta is ``T(theta) x'``
    (:func:`saddlectl.frames.frame_transform`), averaged over ``n_angles`` angles of a half-turn.
    """
    thetas = np.linspace(0.0, np.pi, n_angles, endpoint=False)
    t = frame_transform(thetas, omega_rad_s)
    lab = t @ covariance @ np.swapaxes(t, 1, 2)
    return model.mass_kg * np.diagonal(lab, axis1=1, axis2=2)[:, 3:].mean(axis=0) / sc.k


def predicted_covariance(model, design, levels: NoiseLevels | None) -> np.ndarray:
    """Stationary rotating-frame plant covariance (6, 6) [m^2, m^2/s^2] of the loop.

    With the setup's white technical noise ``levels``
    (:func:`~saddlectl.stability.noise_response.closed_loop_response`); NaN for coloured noise
    (``levels`` None: not predicted) or a loop the noise destabilises.
    """
    if levels is None:
        return np.full((6, 6), np.nan)
    if levels == NoiseLevels():
        return design.closed_loop_covariance()[:6, :6]
    return closed_loop_response(model, design, levels).plant_covariance


@dataclass(frozen=True)
class LtiLqgCheck:
    """Simulated against predicted stationary state of an LTI LQG loop (:func:`check_lti_lqg`).

    Attributes
    ----------
    predicted_variance_m2, simulated_variance_m2 : ndarray (3,)
        Rotating-frame position variances (x', y', z).
    predicted_occupations, simulated_occupations : ndarray (3,)
        Normal-mode occupations (slow transverse, fast transverse, axial), the simulated ones from
        the pooled rotating-frame covariance of the stationary ensemble.
    predicted_kinetic_temperature_K_lab, simulated_kinetic_temperature_K_lab : ndarray (3,)
        ``m <v_i^2> / k_B`` (x, y, z) [K], lab frame, over whole turns.
    settling_time_s : float
        Time after ``feedback_on_s`` until the ensemble's position energy falls to 1.1 times the
        predicted one [s] (NaN if never).
    time_s : ndarray (n_times,)
        Saved times [s].
    trace_position_m : ndarray (n_times, <= 3, 3)
        Lab positions relative to the equilibrium of the first (up to) three particles [m].
    """

    predicted_variance_m2: np.ndarray
    simulated_variance_m2: np.ndarray
    predicted_occupations: np.ndarray
    simulated_occupations: np.ndarray
    predicted_kinetic_temperature_K_lab: np.ndarray
    simulated_kinetic_temperature_K_lab: np.ndarray
    settling_time_s: float
    time_s: np.ndarray
    trace_position_m: np.ndarray


def check_lti_lqg(model, design, *, omega_rad_s: float, sample_rate_hz: float,
                  feedback_on_s: float, stationary_after_s: float, duration_s: float, dt_s: float,
                  n_particles: int, seed: int, plant: str = "full", save_every: int = 1,
                  noise_levels: NoiseLevels | None = None) -> LtiLqgCheck:
    """Run an LTI LQG design on the simulator and compare its stationary state with the prediction.

    Parameters
    ----------
    model : TrapModel
    design : LtiLqgDesign
        :func:`saddlectl.control.lqg.design_lti_lqg` at ``omega_rad_s``.
    omega_rad_s : float
        Rotation rate [rad/s].
    sample_rate_hz : float
        Controller sample rate [Hz].
    feedback_on_s, stationary_after_s, duration_s, dt_s : float
        Feedback switch-on, start of the averaging, simulated time and integrator step [s].
    n_particles : int
    seed : int
    plant : {"full", "linear"}
    save_every : int
        Saved state every n-th step.
    noise_levels : NoiseLevels, optional
        White technical noise of the prediction (:func:`predicted_covariance`; default none; None
        also for coloured noise, which is not predicted: NaN).

    Returns
    -------
    LtiLqgCheck
    """
    eq = model.equilibrium_state[:3]
    modes = normal_modes(model, omega_rad_s)
    ctrl = RotatingLqgController(design, sample_rate_hz, eq, n_particles,
                                 feedback_on_s=feedback_on_s)
    ds = simulate(model, omega=omega_rad_s, duration_s=duration_s, dt_s=dt_s,
                  n_particles=n_particles, seed=seed, plant=plant, controller=ctrl,
                  sample_rate_hz=sample_rate_hz, save_every=save_every)
    rot = to_rotating_frame(ds)
    rel = rot["position"].values - eq
    time = ds["time"].values
    late = whole_turns(time, stationary_after_s, omega_rad_s)
    cov = predicted_covariance(model, design, noise_levels)  # rotating frame, about z_eq
    states = np.concatenate([rel[late], rot["velocity"].values[late]], axis=-1).reshape(-1, 6)
    states = states[np.all(np.isfinite(states), axis=1)]
    lab_v = ds["velocity"].values[late]
    energy = np.nansum(np.nanmean(rel**2, axis=1), axis=1)
    target = 1.1 * np.trace(cov[:3, :3])
    after = np.nonzero((time >= feedback_on_s) & (energy <= target))[0]
    return LtiLqgCheck(
        predicted_variance_m2=np.diag(cov)[:3],
        simulated_variance_m2=np.nanmean(rel[late] ** 2, axis=(0, 1)),
        predicted_occupations=modes.occupations(cov),
        simulated_occupations=modes.occupations(states.T @ states / max(len(states), 1)),
        predicted_kinetic_temperature_K_lab=lab_kinetic_temperature(model, cov, omega_rad_s),
        simulated_kinetic_temperature_K_lab=model.mass_kg * np.nanmean(lab_v**2, axis=(0, 1)) / sc.k,
        settling_time_s=float(time[after[0]] - feedback_on_s) if after.size else float("nan"),
        time_s=time, trace_position_m=ds["position"].values[:, : min(3, n_particles)] - eq)
