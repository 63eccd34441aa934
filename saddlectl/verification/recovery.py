"""Monte Carlo check of a recovery after a state expansion on the nonlinear simulator.

On the nonlinear plant what decides recapture is the largest |r_perp| during the spin-up: the free
trap at omega0 brings back every particle whose excursion stays below the capture radius R_cap and
loses those beyond it. R_cap is measured by :func:`capture_scan` (a :class:`CaptureScan` task:
particles from rest in the rotating frame, no feedback; R_cap = the smallest excursion, within the
excursion window, of a particle lost within the survival window), and a recovery with its
scheduled LQG feedback runs as a :class:`RecoveryRun` task
(:func:`simulate_recovery`), which records every particle's largest excursion during the spin-up
(:class:`ExcursionRecorder`) and the normal-mode occupations of the particles inside the linear
region (:func:`occupation_trace`). The predictions they are compared with are
:mod:`saddlectl.protocols.recovery`; the payloads are picklable, so a study sends them through its
executor. :func:`capture_radius` reads R_cap off a scan, :func:`assess_recovery` gives a simulated
recovery's statistics (recapture with its sigma and Clopper-Pearson bound, time to recool, excursions)
and :func:`compare_recovery` puts them beside the recovery's linear prediction;
:func:`recovery_variables` stacks the comparisons of several recoveries as dataset variables.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import xarray as xr

from saddlectl.control.lqg import RotatingLqgController, ScheduledLqgController
from saddlectl.frames import frame_transform
from saddlectl.linear.gaussian import LinearGaussianModel
from saddlectl.protocols.protocol import Protocol
from saddlectl.protocols.recovery import (
    SpinUp,
    cooling_prediction,
    describe_stages,
    exceedance,
    first_crossing,
)
from saddlectl.results import padded
from saddlectl.simulator import simulate
from saddlectl.simulator.core import to_rotating_frame
from saddlectl.verification.survival import SurvivalEstimate

__all__ = ["RECOVERY_SERIES", "CaptureScan", "ExcursionRecorder", "RecoveryAssessment", "RecoveryRun",
           "assess_recovery", "capture_radius", "capture_scan", "compare_recovery", "occupation_trace",
           "recovery_variables", "simulate_recovery"]

#: the series of :func:`compare_recovery`: their dimensions (after ``recovery``) and units
RECOVERY_SERIES = {
    "time": (("snapshot",), "s"), "occupation": (("snapshot", "mode"), "1"),
    "inside_fraction": (("snapshot",), "1"), "predicted_time": (("predicted_snapshot",), "s"),
    "predicted_occupation": (("predicted_snapshot", "mode"), "1"), "knot_time": (("knot",), "s"),
    "knot_omega": (("knot",), "rad/s"), "max_excursion": (("particle",), "m"),
    "simulated_exceedance": (("excursion_radius",), "1"),
    "predicted_exceedance": (("excursion_radius",), "1"),
    "max_excursion_quantiles_m": (("quantile",), "m"), "final_occupations": (("mode",), "1")}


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


def capture_radius(scan: dict[str, np.ndarray]) -> tuple[float, float]:
    """(R_cap, the largest excursion of a survivor) [m] of a :func:`capture_scan` result.

    R_cap is the smallest excursion of a lost particle: NaN when no scanned particle was lost (the
    radii did not reach beyond the capture region). The largest survivor excursion is 0 when none
    survived.
    """
    survived = np.asarray(scan["survived"], bool)
    excursion = np.asarray(scan["excursion_m"], float)
    lost = excursion[~survived]
    return (float(np.min(lost)) if lost.size else math.nan,
            float(np.max(excursion[survived], initial=0.0)))


@dataclass(frozen=True)
class RecoveryAssessment:
    """The statistics of one simulated recovery (see :func:`assess_recovery`).

    Attributes
    ----------
    recapture : SurvivalEstimate
        Particles inside the linear region at the end, with the binomial sigma and the one-sided
        95 % Clopper-Pearson lower bound.
    time_to_recool_s : float
        From settle to the first snapshot whose occupations are all within the allowed ones,
        widened by three sigma of the ensemble estimate, sqrt(2 / n_inside) (NaN if never) [s].
    inside_fraction : numpy.ndarray
        (n_snapshots,) fraction inside the linear region [1].
    exceedance : numpy.ndarray
        P(max |r_perp| > r) over the spin-up at each of the radii asked for [1].
    excursion_quantiles_m : numpy.ndarray
        Quantiles [m] of the largest excursion.
    outside_linear_fraction, beyond_capture_fraction : float
        Fractions whose largest excursion exceeds the linear radius and the capture radius [1].
    """

    recapture: SurvivalEstimate
    time_to_recool_s: float
    inside_fraction: np.ndarray
    exceedance: np.ndarray
    excursion_quantiles_m: np.ndarray
    outside_linear_fraction: float
    beyond_capture_fraction: float


def assess_recovery(run: dict[str, np.ndarray], *, settle_s: float, allowed, n_particles: int,
                    radius_m: float, capture_radius_m: float, excursion_radii_m,
                    quantiles: Sequence[float]) -> RecoveryAssessment:
    """Recapture, re-cooling and excursions of a :func:`simulate_recovery` result.

    Parameters
    ----------
    run : dict
        The result of :func:`simulate_recovery`.
    settle_s : float
        When Omega settled and the feedback started [s].
    allowed : array_like
        (3,) occupations that count as re-cooled.
    n_particles : int
        Particles simulated.
    radius_m, capture_radius_m : float
        Radius of the linear region and capture radius [m].
    excursion_radii_m : array_like
        Radii [m] of the exceedance distribution.
    quantiles : sequence of float
        Quantiles of the largest excursion, in [0, 1].
    """
    times, occ, counts = run["time"], run["occupation"], run["inside"]
    after = times >= settle_s
    widened = np.asarray(allowed, float) * (1 + 3 * math.sqrt(2 / max(counts[-1], 1)))
    excursion = run["max_excursion_m"]
    radii = np.asarray(excursion_radii_m, float)
    return RecoveryAssessment(
        SurvivalEstimate.from_counts(int(counts[-1]), n_particles),
        first_crossing(times[after] - settle_s, occ[after], widened), counts / n_particles,
        np.mean(excursion[None, :] > radii[:, None], axis=1), np.quantile(excursion, quantiles),
        float(np.mean(excursion > radius_m)), float(np.mean(excursion > capture_radius_m)))


def compare_recovery(run: dict[str, np.ndarray], spin: SpinUp, stages, *, modes, allowed, times_s,
                     radius_m: float, capture_radius_m: float, excursion_radii_m, quantiles: Sequence[float],
                     n_particles: int, energy_scale_J: float) -> dict[str, Any]:
    """One simulated recovery beside its linear prediction: its series and figures by name.

    Parameters
    ----------
    run : dict
        The result of :func:`simulate_recovery`.
    spin : SpinUp
        The predicted spin-up of its protocol (:func:`~saddlectl.protocols.recovery.spin_up`, pass
        probabilities at the linear and the capture radius).
    stages : list of (float, LqgDesign)
        The feedback schedule from settle on.
    modes, allowed, times_s
        Normal modes, re-cooled occupations and prediction times [s] after settle
        (:func:`~saddlectl.protocols.recovery.cooling_prediction`).
    radius_m, capture_radius_m, excursion_radii_m, quantiles, n_particles
        See :func:`assess_recovery`.
    energy_scale_J : float
        m omega0^2 [J] (the stages' input weights in its units, :func:`describe_stages`).

    Returns
    -------
    dict
        Series: ``time``, ``occupation``, ``inside_fraction``, ``predicted_time``,
        ``predicted_occupation``, ``knot_time``, ``knot_omega``, ``max_excursion``,
        ``simulated_exceedance``, ``predicted_exceedance``, ``max_excursion_quantiles_m``,
        ``final_occupations``; figures: the recapture (``recapture_fraction``, ``_sigma``,
        ``_lower_95``, ``predicted_recapture`` = ``predicted_spin_up_pass`` x
        ``predicted_inside_at_end``, ``linear_region_bound``), the excursion fractions, the times to
        recool and the cycle times (settle + time to recool) simulated and predicted [s], ``label``
        and ``stages``.
    """
    pr, settle = spin.protocol, spin.settle_s
    bound, spin_pass = spin.pass_probabilities
    cool = cooling_prediction(stages, spin.covariance_at_settle, modes, allowed, times_s, radius_m)
    sim = assess_recovery(run, settle_s=settle, allowed=allowed, n_particles=n_particles, radius_m=radius_m,
                          capture_radius_m=capture_radius_m, excursion_radii_m=excursion_radii_m,
                          quantiles=quantiles)
    captured, recool, pred_recool = sim.recapture, sim.time_to_recool_s, cool.time_to_recool_s
    return {"time": run["time"], "occupation": run["occupation"], "inside_fraction": sim.inside_fraction,
            "predicted_time": settle + times_s, "predicted_occupation": cool.occupations,
            "knot_time": pr.times_s, "knot_omega": pr.omega_rad_s, "max_excursion": run["max_excursion_m"],
            "simulated_exceedance": sim.exceedance,
            "predicted_exceedance": exceedance(spin.covariances, excursion_radii_m),
            "max_excursion_quantiles_m": sim.excursion_quantiles_m,
            "final_occupations": run["occupation"][-1], "label": pr.label, "settle_time_s": settle,
            "recapture_fraction": captured.fraction, "recapture_sigma": captured.sigma,
            "recapture_lower_95": captured.lower_95, "predicted_recapture": spin_pass * cool.inside_at_end,
            "predicted_spin_up_pass": spin_pass, "predicted_inside_at_end": cool.inside_at_end,
            "linear_region_bound": bound, "simulated_outside_linear_fraction": sim.outside_linear_fraction,
            "simulated_beyond_capture_fraction": sim.beyond_capture_fraction,
            "time_to_recool_s": recool, "predicted_time_to_recool_s": pred_recool,
            "recool_time_ratio": pred_recool / recool if recool > 0 else math.nan,
            "cycle_time_s": settle + recool, "predicted_cycle_time_s": settle + pred_recool,
            "stages": describe_stages(stages, energy_scale_J)}


def recovery_variables(comparisons: Sequence[dict[str, Any]]) -> dict[str, tuple]:
    """The :func:`compare_recovery` results of several recoveries as dataset variables along
    ``recovery``, ``{name: (dims, values, {"units": ...})}``.

    The series (:data:`RECOVERY_SERIES`) are stacked with NaN after the end of a shorter one (a
    recovery of fewer snapshots, knots or particles); every other entry is one number per recovery
    (units ``s`` for a name ending in ``_s``, else ``1``) or one text (``label``, ``stages``).

    Parameters
    ----------
    comparisons : sequence of dict
        One :func:`compare_recovery` result per recovery, in the order of the ``recovery``
        coordinate.
    """
    out = {key: (("recovery", *dims), padded([c[key] for c in comparisons]), {"units": units})
           for key, (dims, units) in RECOVERY_SERIES.items()}
    for key in comparisons[0]:
        if key not in RECOVERY_SERIES:
            values = [c[key] for c in comparisons]
            text = isinstance(values[0], str)
            out[key] = (("recovery",), np.array(values, dtype=str if text else float),
                        {"units": "1" if text else "s" if key.endswith("_s") else "1"})
    return out
