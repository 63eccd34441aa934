"""Monte Carlo verification of a protocol on the nonlinear simulator against its linear prediction.

The ensemble starts from N(s_eq, P0) (the same P0 as the prediction), runs the protocol (and
optionally an extension at its final Omega) and is compared with the predicted lab-frame position
spreads at every snapshot. The standard deviation of a Gaussian sample of n has a relative
standard error of 1/sqrt(2 (n - 1)); the linear prediction is declared to fail at the first
snapshot where a lab axis deviates by more than ``sigmas`` of that error (and 5 %, so that
sub-percent nonlinear corrections of very large ensembles are not flagged). A released protocol
(``light_off_s``) is simulated with the light off from then on (its drive carries the light-off
time; see :func:`saddlectl.simulator.simulate`); pass its prediction from
:meth:`~saddlectl.linear.gaussian.LinearGaussianModel.propagate`, which releases it too.

The check is cut in two so that the simulation can run on any executor: :func:`simulate_protocol`
(the task: a picklable :class:`ProtocolCheck` in, plain arrays out) and :func:`compare_with_prediction`
(in the caller, where the prediction is); :func:`verify` runs both in this process.
The recovery after an expansion is checked the same way: :mod:`saddlectl.verification.recovery`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import xarray as xr

from saddlectl.linear.gaussian import LinearGaussianModel
from saddlectl.protocols.gaussian import peak_separation_m
from saddlectl.protocols.protocol import Protocol
from saddlectl.simulator import simulate

__all__ = ["AXES", "ProtocolCheck", "compare_with_prediction", "figures_at_T", "simulate_protocol", "verify"]

#: the lab axes of the simulated and predicted spreads
AXES = ("x", "y", "z")


@dataclass(frozen=True)
class ProtocolCheck:
    """One Monte Carlo check of a protocol: the payload of :func:`simulate_protocol` (picklable).

    Attributes
    ----------
    lgm : LinearGaussianModel
        The plant's linear-Gaussian model (its ``model`` is simulated).
    protocol : Protocol
        Omega(t) (and feedback windows, force limit, light-off time).
    covariance0 : numpy.ndarray
        (6, 6) lab covariance [m^2, m^2/s, m^2/s^2] of the initial ensemble about the equilibrium.
    n_particles, seed, dt_s, plant
        See :func:`saddlectl.simulator.simulate` (``dt_s`` [s]).
    extend_s : float
        Time [s] simulated beyond T (Omega held at its final value).
    n_snapshots : int
        Number of compared times (evenly spaced in the number of integrator steps).
    linear_fraction : float
        Radius of the linear region in units of the peak separation (for the escape fraction).
    controller : object, optional
        Feedback in the loop (``reset``/``step``, see :func:`saddlectl.simulator.simulate`); an
        MPC controller's solve statistics are returned with the result.
    sample_rate_hz : float, optional
        Sample rate [Hz] of the controller.
    """

    lgm: LinearGaussianModel
    protocol: Protocol
    covariance0: np.ndarray
    n_particles: int
    seed: int
    dt_s: float
    plant: str = "full"
    extend_s: float = 0.0
    n_snapshots: int = 60
    linear_fraction: float = 0.1
    controller: Any = None
    sample_rate_hz: float | None = None


def simulate_protocol(check: ProtocolCheck) -> dict[str, Any]:
    """Simulate the ensemble of one check (a task function for :meth:`StudyContext.map`).

    Parameters
    ----------
    check : ProtocolCheck
        What to simulate.

    Returns
    -------
    dict
        ``time`` (n,) [s], ``simulated_std`` (n, 3) [m] (lab spreads about the equilibrium, from the
        particles alive), ``alive`` (n,) (particle counts), ``outside`` (n,) (fraction of the alive
        particles beyond the linear radius), ``linear_radius_m`` [m] and, with a controller that
        keeps solve statistics (an MPC), ``controller``: ``solve_times_s`` [s],
        ``active_force_fraction`` and ``statuses`` (status -> count).
    """
    protocol, lgm, dt_s = check.protocol, check.lgm, check.dt_s
    total = protocol.duration_s + check.extend_s
    n_steps = round(total / dt_s)
    save_every = max(1, n_steps // check.n_snapshots)
    if check.sample_rate_hz is not None:  # snapshots on controller samples (feedback predictions live there)
        chunk = max(1, round(1.0 / (check.sample_rate_hz * dt_s)))
        save_every = max(chunk, save_every // chunk * chunk)
    initial = lgm.sample_initial_states(check.covariance0, check.n_particles,
                                        np.random.SeedSequence(check.seed).spawn(1)[0])
    controller = check.controller
    ds = simulate(lgm.model, omega=protocol.schedule, duration_s=total, dt_s=dt_s,
                  n_particles=check.n_particles, seed=check.seed, plant=check.plant,
                  save_every=save_every, initial=initial, controller=controller,
                  sample_rate_hz=check.sample_rate_hz,
                  force_limit_N=protocol.force_limit_N if controller is not None else None,
                  show_progress=False)
    dev = ds.position.values - lgm.equilibrium[:3]
    alive = np.isfinite(dev[:, :, 0])
    count = alive.sum(axis=1)
    radius = check.linear_fraction * peak_separation_m(lgm.model)
    outside = (np.where(alive, np.hypot(dev[:, :, 0], dev[:, :, 1]) > radius, False).sum(1)
               / np.maximum(count, 1))
    out = {"time": ds.time.values, "simulated_std": np.sqrt(np.nanmean(dev**2, axis=1)),
           "alive": count, "outside": outside, "linear_radius_m": radius}
    if controller is not None and hasattr(controller, "solve_times_s"):
        out["controller"] = {"solve_times_s": np.asarray(controller.solve_times_s, float),
                             "active_force_fraction": float(controller.active_force_fraction),
                             "statuses": {str(k): int(v) for k, v in controller.statuses.items()}}
    return out


def compare_with_prediction(ensemble: dict[str, Any], predicted_cov: Callable[[np.ndarray], np.ndarray],
                            *, protocol: Protocol, n_particles: int, plant: str,
                            sigmas: float = 3.0) -> xr.Dataset:
    """The simulated spreads of :func:`simulate_protocol` against the linear prediction.

    Parameters
    ----------
    ensemble : dict
        What :func:`simulate_protocol` returned.
    predicted_cov : callable
        ``predicted_cov(times_s) -> (n, 6, 6)`` lab covariances of the linear prediction.
    protocol : Protocol
        The protocol simulated (its T).
    n_particles : int
        Size of the ensemble.
    plant : str
        The simulator's plant (recorded).
    sigmas : float
        Deviation, in standard errors of a sample standard deviation, that fails the prediction.

    Returns
    -------
    xarray.Dataset
        ``simulated_std``, ``predicted_std``, ``std_ratio``, ``std_ratio_sigma`` (time, axis) [m,
        m, 1, 1], ``alive_fraction`` (time), ``outside_linear_fraction`` (time, from the particles
        alive) and attributes ``survival_fraction`` (at T), ``linear_failure_time_s`` (NaN if the
        prediction holds throughout) and the protocol's T.
    """
    times = np.asarray(ensemble["time"], float)
    count = np.asarray(ensemble["alive"])
    sim_std = np.asarray(ensemble["simulated_std"], float)
    pred = np.sqrt(np.einsum("tii->ti", np.asarray(predicted_cov(times))[:, :3, :3]))
    ratio = sim_std / pred
    rel_sigma = 1.0 / np.sqrt(2.0 * np.maximum(count - 1, 1))[:, None] * np.ones((1, 3))
    bad = (np.abs(ratio - 1.0) > np.maximum(sigmas * rel_sigma, 0.05)) | (count[:, None] < 2)
    failing = np.nonzero(bad.any(axis=1))[0]
    i_t = int(np.argmin(np.abs(times - protocol.duration_s)))
    return xr.Dataset(
        {"simulated_std": (("time", "axis"), sim_std, {"units": "m"}),
         "predicted_std": (("time", "axis"), pred, {"units": "m"}),
         "std_ratio": (("time", "axis"), ratio, {"units": "1"}),
         "std_ratio_sigma": (("time", "axis"), rel_sigma, {"units": "1"}),
         "alive_fraction": (("time",), count / n_particles, {"units": "1"}),
         "outside_linear_fraction": (("time",), np.asarray(ensemble["outside"], float), {"units": "1"})},
        coords={"time": ("time", times, {"units": "s"}),
                "axis": ("axis", list(AXES), {"units": "1"})},
        attrs={"survival_fraction": float(count[i_t] / n_particles),
               "index_at_T": i_t, "time_at_T_s": float(times[i_t]),
               "linear_failure_time_s": float(times[failing[0]]) if failing.size else math.nan,
               "linear_radius_m": float(ensemble["linear_radius_m"]), "n_particles": n_particles,
               "plant": plant, "sigmas": sigmas},
    )


def figures_at_T(check: xr.Dataset) -> dict[str, Any]:
    """The figures at T of a :func:`compare_with_prediction` dataset, as plain values.

    Returns
    -------
    dict
        ``simulated_position_std_m`` and ``mc_predicted_position_std_m`` (lists over x, y, z [m]:
        simulated and predicted at the snapshot nearest T), ``std_ratio_sigma`` (the largest
        relative sigma of their ratio [1]), ``survival_fraction``, ``linear_failure_time_s`` [s] and
        ``n_particles``.
    """
    i_t = check.attrs["index_at_T"]
    return {"simulated_position_std_m": check.simulated_std.isel(time=i_t).values.tolist(),
            "mc_predicted_position_std_m": check.predicted_std.isel(time=i_t).values.tolist(),
            "std_ratio_sigma": float(check.std_ratio_sigma.isel(time=i_t).max()),
            "survival_fraction": check.attrs["survival_fraction"],
            "linear_failure_time_s": check.attrs["linear_failure_time_s"],
            "n_particles": check.attrs["n_particles"]}


def verify(lgm: LinearGaussianModel, protocol: Protocol, covariance0: np.ndarray,
           predicted_cov, *, n_particles: int, seed: int, dt_s: float, plant: str = "full",
           extend_s: float = 0.0, n_snapshots: int = 60, linear_fraction: float = 0.1,
           sigmas: float = 3.0, controller=None, sample_rate_hz: float | None = None) -> xr.Dataset:
    """Simulate the protocol and compare the position spreads with the prediction (in this process).

    Parameters
    ----------
    predicted_cov : callable
        ``predicted_cov(times_s) -> (n, 6, 6)`` lab covariances of the linear prediction.
    n_particles, seed, dt_s, plant, extend_s, n_snapshots, linear_fraction, controller, sample_rate_hz
        See :class:`ProtocolCheck`.
    sigmas : float
        See :func:`compare_with_prediction`.

    Returns
    -------
    xarray.Dataset
        See :func:`compare_with_prediction`.
    """
    check = ProtocolCheck(lgm, protocol, np.asarray(covariance0, float), n_particles, seed, dt_s,
                          plant, extend_s, n_snapshots, linear_fraction, controller, sample_rate_hz)
    return compare_with_prediction(simulate_protocol(check), predicted_cov, protocol=protocol,
                                   n_particles=n_particles, plant=plant, sigmas=sigmas)
