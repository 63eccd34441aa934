"""Checks of controller designs on the plant: a sampled LQG design run on the simulator.

:func:`simulate_designs` runs constant-Omega designs (:data:`LoopDesign`: a periodic or LTI
:class:`~saddlectl.control.sampled.SampledLqgDesign`, a
:class:`~saddlectl.control.delay.DelayedLqgDesign` or its
:class:`~saddlectl.control.fixed_point_controller.FixedPointLqg`) in their controller
(:func:`loop_controller`) on :func:`saddlectl.simulator.core.simulate`, with common random
numbers, and compares the rotating-frame energies, normal-mode occupations and lab-frame kinetic
temperatures with the design's prediction (:class:`DesignSimulation`);
:func:`check_design_occupations` is the occupation check of one design (:class:`OccupationCheck`,
gathered over several points in :class:`OccupationChecks`), :func:`check_occupation_point` that
of a named design at one point of the ground-state grid (:class:`OccupationPoint`).
Both start every particle from the design's predicted stationary distribution at sample 0, so no
transient is averaged.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields

import numpy as np
from scipy import constants as sc

from saddlectl.control.delay import DelayedLqgDesign
from saddlectl.control.fixed_point_controller import FixedPointLqg
from saddlectl.control.lqg import energy_weights
from saddlectl.control.occupation_designs import OccupationGrid, grid_point_setup, occupation_design
from saddlectl.control.sampled import SampledLqgDesign
from saddlectl.control.sampled_controller import PeriodicLqgController
from saddlectl.errors import ConfigError, PointStatus
from saddlectl.frames import inverse_frame_transform
from saddlectl.quantum.normal_modes import normal_modes
from saddlectl.results import dataset_variable
from saddlectl.simulator.core import simulate
from saddlectl.verification.ensembles import (
    particle_mean,
    per_particle_occupations,
    sampled_rotating_states,
)

#: the constant-Omega designs the simulator runs: the sampled LQG (periodic or LTI), the LQG of a
#: longer loop latency and its integer (fixed-point) implementation
LoopDesign = SampledLqgDesign | DelayedLqgDesign | FixedPointLqg

__all__ = ["DesignSimulation", "GridChecks", "LoopDesign", "OccupationCheck", "OccupationChecks",
           "OccupationPoint", "check_design_occupations", "check_occupation_point",
           "loop_controller", "plan_grid_checks", "run_design", "simulate_designs"]


def loop_controller(design: LoopDesign, n_particles: int, *, initial_estimate=None):
    """The simulator controller that runs ``design``.

    Parameters
    ----------
    design : SampledLqgDesign, DelayedLqgDesign or FixedPointLqg
        A :class:`~saddlectl.control.sampled.SampledLqgDesign` runs in
        :class:`~saddlectl.control.sampled_controller.PeriodicLqgController`; a
        :class:`~saddlectl.control.delay.DelayedLqgDesign` or
        :class:`~saddlectl.control.fixed_point_controller.FixedPointLqg` in the controller its
        ``make_controller`` builds (state space, integer words).
    n_particles : int
    initial_estimate : ndarray, optional
        The controller's initial estimate or state per particle (default zero).

    Returns
    -------
    PeriodicLqgController, StateSpaceController or FixedPointController

    Raises
    ------
    ConfigError
        ``design`` is none of these types.
    """
    _require_loop_design(design)
    if isinstance(design, SampledLqgDesign):
        return PeriodicLqgController(design, n_particles, initial_estimate=initial_estimate)
    return design.make_controller(n_particles, initial_estimate=initial_estimate)


def _require_loop_design(design) -> None:
    if not isinstance(design, LoopDesign):
        raise ConfigError(f"design: got a {type(design).__name__}, expected a SampledLqgDesign, "
                          "DelayedLqgDesign or FixedPointLqg")


def run_design(model, design: LoopDesign, *, n_particles: int, duration_s: float,
               dt_s: float, seed: int, plant: str = "full"):
    """One run of a constant-Omega design on the simulator, saved at its sample instants.

    The particles start from the design's predicted stationary distribution at sample 0
    (:meth:`~saddlectl.control.sampled.SampledLqgDesign.stationary_initial_states`, drawn with
    ``seed``); the simulator's noise uses the same ``seed``.

    Parameters
    ----------
    model : TrapModel
    design : SampledLqgDesign, DelayedLqgDesign or FixedPointLqg
        Run in :func:`loop_controller`.
    n_particles : int
    duration_s, dt_s : float
        Simulated time and integrator step [s]; 1/(fs dt_s) must be an integer.
    seed : int
    plant : {"full", "linear"}
        Simulator plant.

    Returns
    -------
    xarray.Dataset
        The run of :func:`saddlectl.simulator.core.simulate`.

    Raises
    ------
    ConfigError
        ``dt_s`` does not divide the sample period, or ``design`` is not a :data:`LoopDesign`.
    """
    _require_loop_design(design)
    fs = design.plant.sample_rate_hz
    chunk = round(1.0 / (fs * dt_s))
    if abs(chunk * fs * dt_s - 1.0) > 1e-9:
        raise ConfigError(f"dt_s: 1/(fs dt_s) = {1 / (fs * dt_s):.9g} must be an integer")
    states, estimates = design.stationary_initial_states(np.random.default_rng(seed), n_particles)
    ctrl = loop_controller(design, n_particles, initial_estimate=estimates)
    return simulate(model, omega=design.plant.omega_rad_s, duration_s=duration_s, dt_s=dt_s,
                    n_particles=n_particles, seed=seed, plant=plant, controller=ctrl,
                    sample_rate_hz=fs, delay_samples=design.delay_samples, initial=states,
                    save_every=chunk)


@dataclass(frozen=True)
class DesignSimulation:
    """One design of :func:`simulate_designs` (``result["key"]`` works too, for one release).

    Attributes
    ----------
    simulated_energy_J, simulated_energy_sigma_J : ndarray (3,)
        Simulated rotating-frame energy per axis [J] and its sigma (std over particles of the
        per-particle time average / sqrt(n)).
    predicted_energy_J : ndarray (3,)
        Predicted energy at the same samples [J].
    simulated_mode_occupations, predicted_mode_occupations : ndarray (3,)
        Occupations of the normal modes of the rotating-frame Hamiltonian (slow transverse, fast
        transverse, axial; :mod:`saddlectl.quantum.normal_modes`), from the pooled simulated
        covariance and from the predicted covariance averaged over the samples of a half-turn;
        NaN for a focus that changes shape as it turns (no constant normal modes).
    simulated_kinetic_temperature_K_lab, predicted_kinetic_temperature_K_lab : ndarray (3,)
        Lab-frame kinetic temperatures ``m <v_i^2> / k_B`` (x, y, z) [K] at the sample instants.
    survived : float
        Fraction of the particles that stayed trapped.
    per_particle_energy_J : ndarray (n_alive, 3)
        Time-averaged energy per surviving particle [J].
    """

    simulated_energy_J: np.ndarray
    simulated_energy_sigma_J: np.ndarray
    predicted_energy_J: np.ndarray
    simulated_mode_occupations: np.ndarray
    predicted_mode_occupations: np.ndarray
    simulated_kinetic_temperature_K_lab: np.ndarray
    predicted_kinetic_temperature_K_lab: np.ndarray
    survived: float
    per_particle_energy_J: np.ndarray

    def __getitem__(self, key: str):
        if key not in {f.name for f in fields(self)}:
            raise KeyError(key)
        return getattr(self, key)


def simulate_designs(model, designs: dict[str, LoopDesign], *, n_particles: int,
                     duration_s: float, dt_s: float, seed: int, plant: str = "full",
                     warmup_s: float = 0.0) -> dict[str, DesignSimulation]:
    """Run periodic / LTI designs on :func:`saddlectl.simulator.simulate` and compare with the prediction.

    Each design starts from its own predicted stationary distribution at sample 0
    (:meth:`SampledLqgDesign.stationary_initial_states`, drawn with ``seed``) and is simulated with
    the same simulator ``seed`` (common random numbers), the integrator step ``dt_s`` (1/(fs dt_s)
    must be an integer) and the chosen ``plant``; samples before ``warmup_s`` are discarded.

    Parameters
    ----------
    model : TrapModel
    designs : dict of str to SampledLqgDesign, DelayedLqgDesign or FixedPointLqg
        Constant-Omega designs by name (each run in :func:`loop_controller`).
    n_particles : int
    duration_s, dt_s : float
        Simulated time and integrator step [s].
    seed : int
    plant : str
        Simulator plant (``"full"`` or ``"linear"``).
    warmup_s : float
        Discarded initial time [s].

    Returns
    -------
    dict of str to DesignSimulation
    """
    return {name: _compare(model, des, run_design(model, des, n_particles=n_particles,
                                                  duration_s=duration_s, dt_s=dt_s, seed=seed,
                                                  plant=plant), warmup_s)
            for name, des in designs.items()}


def _compare(model, des, ds, warmup_s: float) -> DesignSimulation:
    fs = des.plant.sample_rate_hz
    states = sampled_rotating_states(ds, equilibrium_m=des.plant.equilibrium_m,
                                     theta0_rad=des.plant.theta0_rad,
                                     omega_rad_s=des.plant.omega_rad_s, sample_rate_hz=fs,
                                     warmup_s=warmup_s)
    rot = states.rotating
    q = np.diag(energy_weights(model, des.plant.omega_rad_s))
    e = (rot[..., :3] ** 2 * q[:3] + rot[..., 3:] ** 2 * q[3:]).mean(axis=0)
    per = des.energy(model).energy_per_sample_J
    idx = states.samples % des.n_gains if des.periodic else states.samples
    energy = particle_mean(e)
    pooled = rot.reshape(-1, 6)
    pooled = pooled[np.all(np.isfinite(pooled), axis=1)]
    lab_cov = des.state_covariance  # one half-turn of samples: the turn average
    t_inv_pred = inverse_frame_transform(des.plant.theta0_rad + des.plant.omega_rad_s
                                         * np.arange(lab_cov.shape[0]) / fs, des.plant.omega_rad_s)
    rot_pred = (t_inv_pred @ lab_cov @ np.swapaxes(t_inv_pred, 1, 2)).mean(axis=0)
    lab_v = states.lab[..., 3:]
    if model.rigid:
        modes = normal_modes(model, des.plant.omega_rad_s)
        occupations = (modes.occupations(pooled.T @ pooled / max(len(pooled), 1)),
                       modes.occupations(rot_pred))
    else:  # a focus that changes shape as it turns has no constant normal modes
        occupations = (np.full(3, np.nan), np.full(3, np.nan))
    return DesignSimulation(
        simulated_energy_J=energy.mean, simulated_energy_sigma_J=energy.sigma,
        predicted_energy_J=per[idx].mean(axis=0),
        simulated_mode_occupations=occupations[0], predicted_mode_occupations=occupations[1],
        simulated_kinetic_temperature_K_lab=model.mass_kg * np.mean(lab_v**2, axis=(0, 1)) / sc.k,
        predicted_kinetic_temperature_K_lab=model.mass_kg * np.diagonal(
            lab_cov, axis1=1, axis2=2)[:, 3:].mean(axis=0) / sc.k,
        survived=float(states.alive.mean()), per_particle_energy_J=e)


@dataclass(frozen=True)
class OccupationCheck:
    """Simulated against predicted normal-mode occupations of one design (:func:`check_design_occupations`).

    Attributes
    ----------
    predicted : ndarray (3,)
        Occupations of the design's covariance at the same samples (slow transverse, fast
        transverse, axial).
    simulated, sigma : ndarray (3,)
        Mean over particles of each particle's time-averaged occupation, and its 1-sigma error
        (particle-to-particle std / sqrt(n); NaN with one survivor).
    survived : float
        Fraction of the particles that stayed trapped.
    n_samples : int
        Sample instants averaged per particle.
    """

    predicted: np.ndarray
    simulated: np.ndarray
    sigma: np.ndarray
    survived: float
    n_samples: int

    def as_record(self) -> dict:
        """The check as JSON-able lists (a task result)."""
        return {"predicted": self.predicted.tolist(), "simulated": self.simulated.tolist(),
                "sigma": (self.sigma.tolist() if np.ndim(self.sigma) else [math.nan] * 3),
                "survived": self.survived, "n_samples": self.n_samples}


def check_design_occupations(model, design: SampledLqgDesign, *, n_particles: int,
                             duration_s: float, warmup_s: float, substeps: int, seed: int,
                             plant: str = "full", modes=None) -> OccupationCheck:
    """Simulated and predicted mode occupations of one design on the plant.

    The design starts from its predicted stationary distribution and runs in
    :class:`~saddlectl.control.sampled_controller.PeriodicLqgController` on the simulator
    (:func:`run_design`, ``substeps`` integrator steps per sample). Each particle's
    rotating-frame state at the sample instants after ``warmup_s`` gives its time-averaged
    occupation per mode, ``<x' W_k x'> - 1/2``
    (:func:`~saddlectl.verification.ensembles.per_particle_occupations`); the estimate is their
    mean over particles and its sigma their spread / sqrt(n).

    Parameters
    ----------
    model : TrapModel
    design : SampledLqgDesign
        A constant-Omega periodic or LTI design.
    n_particles : int
    duration_s, warmup_s : float
        Simulated and discarded time [s].
    substeps : int
        Integrator steps per sample.
    seed : int
    plant : {"full", "linear"}
    modes : NormalModes, optional
        The normal modes at the design's Omega (default computed).

    Returns
    -------
    OccupationCheck
    """
    omega, fs = design.plant.omega_rad_s, design.plant.sample_rate_hz
    modes = normal_modes(model, omega) if modes is None else modes
    ds = run_design(model, design, n_particles=n_particles, duration_s=duration_s,
                    dt_s=1.0 / (fs * substeps), seed=seed, plant=plant)
    states = sampled_rotating_states(ds, equilibrium_m=design.plant.equilibrium_m,
                                     theta0_rad=design.plant.theta0_rad, omega_rad_s=omega,
                                     sample_rate_hz=fs, warmup_s=warmup_s)
    occupation = particle_mean(per_particle_occupations(states.rotating, modes))
    t_inv = states.inverse_transforms
    cov = design.state_covariance[states.samples % design.n_gains]
    predicted = modes.occupations((t_inv @ cov @ np.swapaxes(t_inv, 1, 2)).mean(axis=0))
    return OccupationCheck(predicted=predicted, simulated=occupation.mean, sigma=occupation.sigma,
                           survived=float(states.alive.mean()), n_samples=int(states.rotating.shape[0]))


@dataclass(frozen=True)
class OccupationPoint:
    """A named design at one point of the pressure x efficiency grid, checked on the plant.

    Attributes
    ----------
    setup_json : str
        The setup's data as JSON text (the point is
        :func:`~saddlectl.control.occupation_designs.grid_point_setup` of it).
    omega_rad_s : float
        Rotation rate [rad/s].
    sample_rate_hz : float
        Controller sample rate [Hz].
    pressure_Pa : float
        Gas pressure [Pa].
    efficiencies : (float, float, float)
        Detection efficiencies x, y, z.
    design : str
        ``family/state_weight/input_weight``
        (:func:`~saddlectl.control.occupation_designs.occupation_design`).
    seed : int
    n_particles : int
    duration_s, warmup_s : float
        Simulated and discarded time [s].
    substeps : int
        Integrator steps per sample.
    plant : {"full", "linear"}
    """

    setup_json: str
    omega_rad_s: float
    sample_rate_hz: float
    pressure_Pa: float
    efficiencies: tuple[float, float, float]
    design: str
    seed: int
    n_particles: int
    duration_s: float
    warmup_s: float
    substeps: int
    plant: str = "full"


def check_occupation_point(point: OccupationPoint) -> OccupationCheck:
    """:func:`check_design_occupations` of the named design at one grid point.

    Parameters
    ----------
    point : OccupationPoint

    Returns
    -------
    OccupationCheck
    """
    from saddlectl.model import TrapModel

    model = TrapModel(grid_point_setup(json.loads(point.setup_json), pressure_Pa=point.pressure_Pa,
                                       efficiencies=point.efficiencies))
    modes = normal_modes(model, point.omega_rad_s)
    design = occupation_design(model, modes, point.omega_rad_s, point.sample_rate_hz, point.design)
    return check_design_occupations(model, design, n_particles=point.n_particles,
                                    duration_s=point.duration_s, warmup_s=point.warmup_s,
                                    substeps=point.substeps, seed=point.seed, plant=point.plant,
                                    modes=modes)


@dataclass(frozen=True)
class OccupationChecks:
    """:class:`OccupationCheck` of several points side by side (:meth:`from_records`).

    Attributes
    ----------
    predicted, simulated, sigma : ndarray (n_points, 3)
        As in :class:`OccupationCheck` (NaN for a point without a check).
    survived : ndarray (n_points,)
        Surviving fraction per point (NaN without a check).
    status : tuple of str
        :class:`~saddlectl.errors.PointStatus` text per point: ``ok``, ``no design`` (nothing to
        check) or ``failed`` with the reason.
    """

    predicted: np.ndarray
    simulated: np.ndarray
    sigma: np.ndarray
    survived: np.ndarray
    status: tuple[str, ...]

    @classmethod
    def from_records(cls, records: Sequence[OccupationCheck | Mapping | str | None]
                     ) -> OccupationChecks:
        """Gather the checks of several points.

        Parameters
        ----------
        records : sequence of OccupationCheck, Mapping, str or None
            Per point: its check (or :meth:`OccupationCheck.as_record`), None where there was no
            design to check, or the status text of a check that failed.

        Returns
        -------
        OccupationChecks
        """
        n = len(records)
        pred, sim, sig = (np.full((n, 3), np.nan) for _ in range(3))
        survived, status = np.full(n, np.nan), []
        for j, r in enumerate(records):
            if r is None:
                status.append(PointStatus.NO_DESIGN.describe())
            elif isinstance(r, str):
                status.append(r)
            else:
                if isinstance(r, OccupationCheck):
                    r = r.as_record()
                pred[j], sim[j], sig[j], survived[j] = (r["predicted"], r["simulated"], r["sigma"],
                                                        r["survived"])
                status.append(PointStatus.OK.describe())
        return cls(predicted=pred, simulated=sim, sigma=sig, survived=survived,
                   status=tuple(status))

    @property
    def deviation_sigma(self) -> np.ndarray:
        """``(simulated - predicted) / sigma`` per point and mode (NaN without a check)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return (self.simulated - self.predicted) / self.sigma


@dataclass(frozen=True)
class GridChecks:
    """The Monte Carlo checks of an occupation grid: the points, their designs and payloads
    (:func:`plan_grid_checks`).

    Attributes
    ----------
    keys : tuple of str
        Task key per asked point, ``mc/<j>``.
    pressures_Pa, efficiencies : tuple of float
        The grid point each asked point snapped to: pressure [Pa] and total efficiency eta.
    designs : tuple of str
        The design checked there: the lowest total occupation
        (:meth:`~saddlectl.control.occupation_designs.OccupationGrid.lowest_total_design`; "" where
        no design has all three modes, and no check).
    tasks : dict of str to OccupationPoint
        The payloads of the points with a design (:func:`check_occupation_point`), by key.
    description : str
        Particles, simulated time and plant (the ``long_name`` of the simulated occupations).
    """

    keys: tuple[str, ...]
    pressures_Pa: tuple[float, ...]
    efficiencies: tuple[float, ...]
    designs: tuple[str, ...]
    tasks: dict[str, OccupationPoint]
    description: str

    def variables(self, checks: OccupationChecks) -> dict[str, tuple]:
        """The points and their ``checks`` (in the order of :attr:`keys`) as dataset variables
        along ``mc_point`` (and ``mode``): ``mc_pressure_Pa`` [Pa], ``mc_efficiency``,
        ``mc_design``, ``mc_predicted_occupation``, ``mc_simulated_occupation``,
        ``mc_simulated_sigma``, ``mc_deviation_sigma``, ``mc_survived`` and ``mc_status``."""
        pt, var = ("mc_point",), dataset_variable
        return {
            "mc_pressure_Pa": var(pt, np.array(self.pressures_Pa), "Pa"),
            "mc_efficiency": var(pt, np.array(self.efficiencies)),
            "mc_design": var(pt, np.array(self.designs, dtype=str)),
            "mc_predicted_occupation": var((*pt, "mode"), checks.predicted),
            "mc_simulated_occupation": var((*pt, "mode"), checks.simulated,
                                           long_name=self.description),
            "mc_simulated_sigma": var((*pt, "mode"), checks.sigma,
                                      long_name="particle-to-particle std / sqrt(n)"),
            "mc_deviation_sigma": var((*pt, "mode"), checks.deviation_sigma,
                                      long_name="(simulated - predicted) / sigma"),
            "mc_survived": var(pt, checks.survived),
            "mc_status": var(pt, np.array(checks.status, dtype=str))}


def plan_grid_checks(grid: OccupationGrid, points, *, setup_json: str, omega_rad_s: float,
                     sample_rate_hz: float, axis_efficiencies, seed_sequence: np.random.SeedSequence,
                     n_particles: int, duration_s: float, warmup_s: float, substeps: int,
                     plant: str = "full") -> GridChecks:
    """Snap each (pressure, efficiency) point to the grid and choose the design to check there.

    Parameters
    ----------
    grid : OccupationGrid
        The evaluated grid (:meth:`~saddlectl.control.occupation_designs.OccupationGrid.nearest`
        point in log, its :meth:`~saddlectl.control.occupation_designs.OccupationGrid.lowest_total_design`).
    points : sequence of (float, float)
        Pressure [Pa] and total efficiency eta of each point to check.
    setup_json : str
        The setup's data as JSON text (:class:`OccupationPoint`).
    omega_rad_s, sample_rate_hz : float
        Rotation rate [rad/s] and controller sample rate [Hz] of the grid's designs.
    axis_efficiencies : sequence of (float, float, float)
        Detection efficiencies (x, y, z) of each efficiency of the grid.
    seed_sequence : numpy.random.SeedSequence
        One spawned child per point seeds its check.
    n_particles, duration_s, warmup_s, substeps, plant
        As :class:`OccupationPoint` (times in s).

    Returns
    -------
    GridChecks
    """
    children = seed_sequence.spawn(len(points))
    keys, pressures, etas, designs, tasks = [], [], [], [], {}
    for j, (p, eta) in enumerate(points):
        i, k = grid.nearest(p, eta)
        design = grid.lowest_total_design(i, k)
        keys.append(f"mc/{j}")
        pressures.append(float(grid.pressures_Pa[i]))
        etas.append(float(grid.efficiencies[k]))
        designs.append(design)
        if design:
            tasks[keys[-1]] = OccupationPoint(
                setup_json, omega_rad_s, sample_rate_hz, pressures[-1], axis_efficiencies[k], design,
                int(children[j].generate_state(1)[0]), n_particles=n_particles,
                duration_s=duration_s, warmup_s=warmup_s, substeps=substeps, plant=plant)
    return GridChecks(tuple(keys), tuple(pressures), tuple(etas), tuple(designs), tasks,
                      f"{n_particles} particles, {duration_s:g} s, {plant} plant")
