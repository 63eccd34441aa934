"""Monte Carlo verification of a protocol on the nonlinear simulator against its linear prediction.

The ensemble starts from N(s_eq, P0) (the same P0 as the prediction), runs the protocol (and
optionally an extension at its final Omega) and is compared with the predicted lab-frame position
spreads at every snapshot. The standard deviation of a Gaussian sample of n has a relative
standard error of 1/sqrt(2 (n - 1)); the linear prediction is declared to fail at the first
snapshot where a lab axis deviates by more than ``sigmas`` of that error (and 5 %, so that
sub-percent nonlinear corrections of very large ensembles are not flagged). A released protocol
(``light_off_s``) is simulated with the light off from then on (its drive carries the light-off
time; see :func:`saddlectl.simulator.simulate`); pass its prediction from
:meth:`~saddlectl.protocols.gaussian.LinearGaussianModel.propagate`, which releases it too.

The check is cut in two so that the simulation can run on any executor: :func:`simulate_protocol`
(the task: a picklable :class:`ProtocolCheck` in, plain arrays out) and :func:`compare_with_prediction`
(in the caller, where the prediction is); :func:`verify` runs both in this process.

The recovery after an expansion (:mod:`saddlectl.protocols.recovery`) is checked the same way: the
capture radius of the free trap is measured by :func:`capture_scan` (a :class:`CaptureScan` task),
and a recovery with its scheduled LQG feedback runs as a :class:`RecoveryRun` task
(:func:`simulate_recovery`), which records every particle's largest excursion during the spin-up
(:class:`ExcursionRecorder`) and the normal-mode occupations of the particles inside the linear
region (:func:`occupation_trace`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import xarray as xr

from saddlectl.control.lqg import RotatingLqgController, ScheduledLqgController
from saddlectl.frames import frame_transform
from saddlectl.protocols.gaussian import LinearGaussianModel, peak_separation_m
from saddlectl.protocols.protocol import Protocol
from saddlectl.simulator import simulate
from saddlectl.simulator.core import to_rotating_frame

__all__ = ["AXES", "CaptureScan", "ExcursionRecorder", "ProtocolCheck", "RecoveryRun", "capture_scan",
           "compare_with_prediction", "occupation_trace", "simulate_protocol", "simulate_recovery", "verify"]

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


# ------------------------------------------------------------------------------------ recovery
@dataclass(frozen=True)
class CaptureScan:
    """The capture scan of the free trap (payload of :func:`capture_scan`, picklable).

    Attributes
    ----------
    model : TrapModel
        The plant.
    omega_rad_s : float
        Rotation rate [rad/s] of the free trap.
    radii_m : tuple of float
        Start radii [m] (at rest in the rotating frame).
    directions : int
        Start angles per radius (evenly spaced over pi).
    window_s : float
        The excursion of a particle is its largest |r_perp| [m] within this time [s].
    duration_s : float
        Survival window [s].
    dt_s : float
        Integrator step [s].
    plant : str
        The simulator's plant.
    seed : int
        Seed of the simulation.
    """

    model: Any
    omega_rad_s: float
    radii_m: tuple[float, ...]
    directions: int
    window_s: float
    duration_s: float
    dt_s: float
    plant: str
    seed: int


def capture_scan(scan: CaptureScan) -> dict[str, np.ndarray]:
    """Excursions and survival of particles started at rest in the rotating frame (a task function).

    R_cap, the capture radius, is the smallest excursion of a lost particle (every scanned particle
    with a smaller excursion survived): ``excursion_m[~survived].min()``.

    Returns
    -------
    dict
        ``start_radius_m``, ``excursion_m`` [m] and ``survived`` (bool), one per scanned particle
        (radius-major).
    """
    model = scan.model
    eq = np.asarray(model.equilibrium_state, float)
    angles = np.pi * np.arange(scan.directions) / scan.directions
    radii = np.repeat(np.asarray(scan.radii_m, float), angles.size)
    phi = np.tile(angles, len(scan.radii_m))
    rot = np.zeros((radii.size, 6))
    rot[:, 0], rot[:, 1] = radii * np.cos(phi), radii * np.sin(phi)
    initial = eq + rot @ frame_transform(0.0, scan.omega_rad_s).T
    save = max(1, round(10e-9 / scan.dt_s))
    ds = simulate(model, omega=scan.omega_rad_s, duration_s=scan.duration_s, dt_s=scan.dt_s,
                  n_particles=radii.size, seed=scan.seed, initial=initial, save_every=save, plant=scan.plant)
    window = ds.time.values <= scan.window_s
    r = np.hypot(ds["position"].values[window, :, 0], ds["position"].values[window, :, 1])
    excursion = np.nanmax(np.where(np.isfinite(r), r, np.inf), axis=0)
    return {"start_radius_m": radii, "excursion_m": excursion, "survived": ds["survived"].values}


class ExcursionRecorder:
    """Wraps a controller; keeps each particle's largest measured |r_perp| [m] on a time window.

    Parameters
    ----------
    inner : controller
        The controller in the loop (``reset``, ``step(t, y)``).
    equilibrium_m : array_like
        Lab equilibrium position [m] (its x, y are the centre).
    n : int
        Number of particles.
    start_s, stop_s : float
        Window [s] of the recorded excursions.
    """

    def __init__(self, inner, equilibrium_m, n: int, *, start_s: float, stop_s: float):
        self.inner, self.eq, self.start, self.stop = inner, np.asarray(equilibrium_m, float), start_s, stop_s
        self.max_r = np.zeros(n)

    def reset(self) -> None:
        """Reset the inner controller and the excursions."""
        self.inner.reset()
        self.max_r[:] = 0.0

    def step(self, t: float, y: np.ndarray) -> np.ndarray:
        """Record the measured excursions at ``t`` [s] and return the inner controller's force [N]."""
        if self.start <= t <= self.stop:
            r = np.hypot(y[:, 0] - self.eq[0], y[:, 1] - self.eq[1])
            self.max_r = np.fmax(self.max_r, np.where(np.isfinite(r), r, np.inf))
        return self.inner.step(t, y)


def occupation_trace(ds: xr.Dataset, modes, equilibrium_m, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Normal-mode occupations of the particles inside the linear region, at every snapshot.

    Parameters
    ----------
    ds : xarray.Dataset
        A simulation (:func:`saddlectl.simulator.simulate`).
    modes : NormalModes
        Normal modes (rotating frame) whose occupations are estimated.
    equilibrium_m : array_like
        (3,) equilibrium position [m].
    radius_m : float
        Radius [m] of the linear region (|r_perp| below it counts as inside).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        (n_times, 3) occupations (NaN with six particles inside or fewer) and (n_times,) counts.
    """
    rot = to_rotating_frame(ds)
    rel = rot["position"].values - np.asarray(equilibrium_m, float)
    states = np.concatenate([rel, rot["velocity"].values], axis=-1)
    inside = np.all(np.isfinite(states), axis=-1) & (np.hypot(rel[..., 0], rel[..., 1]) < radius_m)
    occ = np.full((states.shape[0], 3), np.nan)
    counts = inside.sum(axis=1)
    for i in range(states.shape[0]):
        if counts[i] > 6:
            s = states[i, inside[i]]
            occ[i] = modes.occupations(s.T @ s / counts[i])
    return occ, counts


@dataclass(frozen=True)
class RecoveryRun:
    """One recovery on the simulator (payload of :func:`simulate_recovery`, picklable).

    Attributes
    ----------
    lgm : LinearGaussianModel
        The plant (its model is simulated; its sampler draws the initial states).
    protocol : Protocol
        Expansion + spin-up + hold (:func:`~saddlectl.protocols.recovery.recovery_protocol`).
    settle_s : float
        When Omega settles and the feedback starts [s].
    stages : tuple of (float, LqgDesign)
        The feedback schedule from settle on.
    covariance0 : numpy.ndarray
        (6, 6) lab covariance of the initial ensemble.
    omega0_rad_s : float
        The rate Omega settles at [rad/s].
    expansion_end_s : float
        Start [s] of the recorded excursions (T of the expansion); they end at settle.
    modes : NormalModes
        Normal modes at omega0 (the occupations).
    radius_m : float
        Radius [m] of the linear region.
    n_particles, seed, dt_s, plant, n_snapshots, sample_rate_hz
        See :func:`saddlectl.simulator.simulate`; the initial states are drawn from the first child
        of ``SeedSequence(seed)``.
    """

    lgm: LinearGaussianModel
    protocol: Protocol
    settle_s: float
    stages: tuple
    covariance0: np.ndarray
    omega0_rad_s: float
    expansion_end_s: float
    modes: Any
    radius_m: float
    n_particles: int
    seed: int
    dt_s: float
    plant: str
    n_snapshots: int
    sample_rate_hz: float


def simulate_recovery(run: RecoveryRun) -> dict[str, np.ndarray]:
    """Run one recovery with its scheduled LQG feedback (a task function).

    Returns
    -------
    dict
        ``time`` [s], ``occupation`` (n, 3) and ``inside`` (n,) from :func:`occupation_trace`, and
        ``max_excursion_m`` (n_particles,), each particle's largest measured |r_perp| [m] between
        the end of the expansion and settle.
    """
    pr, n, settle = run.protocol, run.n_particles, run.settle_s
    eq = np.asarray(run.lgm.model.equilibrium_state[:3], float)
    theta0 = float(pr.theta(settle)) - run.omega0_rad_s * settle
    sched = ScheduledLqgController(
        [(s, RotatingLqgController(d, run.sample_rate_hz, eq, n, theta0_rad=theta0)) for s, d in run.stages],
        on_s=settle)
    ctrl = ExcursionRecorder(sched, eq, n, start_s=run.expansion_end_s, stop_s=settle)
    n_steps = round(pr.duration_s / run.dt_s)
    initial = run.lgm.sample_initial_states(run.covariance0, n, np.random.SeedSequence(run.seed).spawn(1)[0])
    ds = simulate(run.lgm.model, omega=pr.schedule, duration_s=pr.duration_s, dt_s=run.dt_s, n_particles=n,
                  seed=run.seed, plant=run.plant, save_every=max(1, n_steps // run.n_snapshots),
                  initial=initial, controller=ctrl, sample_rate_hz=run.sample_rate_hz)
    occ, counts = occupation_trace(ds, run.modes, eq, run.radius_m)
    return {"time": ds.time.values, "occupation": occ, "inside": counts, "max_excursion_m": ctrl.max_r}
