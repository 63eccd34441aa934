"""Task payloads and task functions of the study kind ``lens_vs_paraxial``.

Three kinds of task, each a frozen dataclass sent through
:meth:`~saddlectl.studies.registry.StudyContext.map` and a function that rebuilds the point's
setup (:func:`~saddlectl.studies.map_tasks.point_setup`) and calls the layer that computes it:

* :class:`LensTask` -> :func:`lens_task`: one (force model, aperture, polarisation, f0) focus,
  :func:`saddlectl.stability.lens.lens_point`;
* :class:`WindowTask` -> :func:`window_task`: the feasibility window at one NA,
  :func:`saddlectl.stability.lens.setup_lens_window`;
* :class:`LensMonteCarloTask` -> :func:`lens_monte_carlo`: one Monte Carlo case on the nonlinear
  plant with the vectorial field (its force surrogate,
  :func:`saddlectl.simulator.force_surrogate.fit_force_surrogate`),
  :func:`saddlectl.verification.monte_carlo.periodic_state_check`.

Their fields become dataset variables as the tables :data:`FOCUS_FIELDS`, :data:`WINDOW_FIELDS`
and :data:`MONTE_CARLO_FIELDS` describe (:mod:`saddlectl.studies.task_fields`);
:func:`window_variables` and :func:`monte_carlo_variables` run the windows and the Monte Carlo
cases and return their variables.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from saddlectl.errors import PointStatus, SaddlectlError
from saddlectl.model import TrapModel
from saddlectl.simulator.force_surrogate import fit_force_surrogate
from saddlectl.stability.lens import LensPoint, lens_point, setup_lens_window
from saddlectl.studies.map_tasks import point_setup
from saddlectl.studies.payloads import model_of
from saddlectl.studies.task_fields import FieldSpec, gather_variables
from saddlectl.verification.monte_carlo import periodic_state_check

__all__ = ["FOCUS_FIELDS", "MONTE_CARLO_FIELDS", "WINDOW_FIELDS", "LensMonteCarloTask", "LensTask",
           "WindowTask", "case_label", "lens_monte_carlo", "lens_task", "monte_carlo_variables",
           "window_task", "window_variables"]

#: the fields of :func:`lens_task` as dataset variables (after force, aperture, polarization, f0)
FOCUS_FIELDS = {
    "transmission": FieldSpec((), "1", "power at the focus / pupil"),
    "omega_rad_s": FieldSpec(("axis",), "rad/s", "orientation-averaged focal frequencies (x' negative: "
                                                 "trapping, i.e. no saddle)"),
    "omega_x2": FieldSpec((), "rad^2/s^2", "anti-trapping curvature"),
    "z_eq_m": FieldSpec((), "m", "axial equilibrium"),
    "omega_c_rad_s": FieldSpec((), "rad/s", "closed form, average shape"),
    "omega_c_floquet_rad_s": FieldSpec((), "rad/s", "Floquet threshold"),
    "growth_per_s": FieldSpec(("omega_ratio",), "1/s", "Floquet growth rate (linear polarisation)"),
    "status": FieldSpec((), "1", fill=""),
}
#: the fields of :func:`window_task` as dataset variables (along the NA)
WINDOW_FIELDS = {
    "saddle_filling_factor_max": FieldSpec((), "1", "largest f0 with a saddle (behind the aperture)"),
    "axial_equilibrium_filling_factor_min": FieldSpec(
        (), "1", "smallest f0 with an axial equilibrium (scattering; NaN: no window)"),
}
#: the fields of :func:`lens_monte_carlo` as dataset variables (``mc_`` + field, along the cases)
MONTE_CARLO_FIELDS = {
    "omega_rad_s": FieldSpec((), "rad/s"),
    "predicted_growth_per_s": FieldSpec((), "1/s", "mean-square growth rate of the periodic linearisation"),
    "survival": FieldSpec((), "1"),
    "simulated_var_m2": FieldSpec(("axis",), "m^2"),
    "sigma_var_m2": FieldSpec(("axis",), "m^2"),
    "predicted_var_m2": FieldSpec(("axis",), "m^2"),
    "surrogate_error": FieldSpec((), "1", "largest surrogate force error / largest force in its region"),
    "surrogate": FieldSpec((), "1", fill=""),
    "status": FieldSpec((), "1", fill=""),
}


@dataclass(frozen=True)
class LensTask:
    """Payload of :func:`lens_task`.

    Attributes
    ----------
    base_setup : str
        JSON of the study's setup with the vectorial focus.
    overrides : tuple of (str, value)
        Dotted setup keys of the point (filling factor, aperture, polarisation, scattering).
    map_omega_ratios : tuple of float
        Omega / Omega_c of the Floquet growth rates [1].
    floquet : bool
        Floquet threshold and growth rates for linear polarisation.
    """

    base_setup: str
    overrides: tuple[tuple[str, float | bool | str], ...]
    map_omega_ratios: tuple[float, ...]
    floquet: bool


def lens_task(task: LensTask) -> dict:
    """One focus (a task function): the fields of :class:`~saddlectl.stability.lens.LensPoint`."""
    try:
        model = TrapModel(point_setup(task.base_setup, dict(task.overrides)))
    except (SaddlectlError, ArithmeticError) as exc:
        point = LensPoint.failed(str(exc).splitlines()[0], len(task.map_omega_ratios))
    else:
        point = lens_point(model, omega_ratios=task.map_omega_ratios, floquet=task.floquet)
    return dataclasses.asdict(point)


@dataclass(frozen=True)
class WindowTask:
    """Payload of :func:`window_task`: the study's setup (JSON) and the NA of the clipped lens."""

    base_setup: str
    numerical_aperture: float


def window_task(task: WindowTask) -> dict:
    """The lens window at one NA (a task function): f0_max (saddle), f0_min (axial equilibrium)."""
    setup = point_setup(task.base_setup, {"laser.numerical_aperture": task.numerical_aperture,
                                          "beam.focusing.aperture": True})
    window = setup_lens_window(setup)
    return {"saddle_filling_factor_max": window.saddle_filling_factor_max,
            "axial_equilibrium_filling_factor_min": window.axial_equilibrium_filling_factor_min}


@dataclass(frozen=True)
class LensMonteCarloTask:
    """Payload of :func:`lens_monte_carlo`: one case and its ensemble.

    Attributes
    ----------
    base_setup : str
        JSON of the study's setup (vectorial focus, gradient force only).
    aperture : bool
        Clipped at the NA.
    filling_factor : float
        f0 of the pupil field [1].
    polarization : str
        ``laser.polarization`` of the case.
    omega_ratio : float
        Omega / Omega_c of the average shape (closed form) [1].
    n_particles, save_every, seed : int
        Ensemble size, steps between saved states, root seed.
    duration_s, dt_s : float
        Simulated time and integrator step [s].
    """

    base_setup: str
    aperture: bool
    filling_factor: float
    polarization: str
    omega_ratio: float
    n_particles: int
    duration_s: float
    dt_s: float
    save_every: int
    seed: int


def _case_model(base_setup: str, filling_factor: float, aperture: bool, polarization: str) -> TrapModel:
    """The model of a Monte Carlo case (:func:`model_of`, cached: cases at other rates of the same
    lens share it, and with it the force surrogate's fit)."""
    return model_of(point_setup(base_setup, {"beam.focusing.filling_factor": filling_factor,
                                             "beam.focusing.aperture": aperture,
                                             "laser.polarization": polarization}).model_dump_json())


def lens_monte_carlo(task: LensMonteCarloTask) -> dict:
    """One Monte Carlo case (a task function): simulated and predicted lab variances, survival.

    Returns
    -------
    dict
        ``omega_rad_s`` [rad/s], ``predicted_growth_per_s`` [1/s], ``survival`` [1],
        ``simulated_var_m2``, ``sigma_var_m2``, ``predicted_var_m2`` (3,) [m^2],
        ``surrogate_error`` [1], ``surrogate`` (its description) and ``status`` (NaN and
        ``"failed: ..."`` for what could not be computed).
    """
    nan3 = [math.nan] * 3
    out = {"omega_rad_s": math.nan, "predicted_growth_per_s": math.nan, "survival": math.nan,
           "simulated_var_m2": nan3, "sigma_var_m2": nan3, "predicted_var_m2": nan3,
           "surrogate_error": math.nan, "surrogate": "", "status": PointStatus.OK.describe()}
    try:
        model = _case_model(task.base_setup, task.filling_factor, task.aperture, task.polarization)
        omega = task.omega_ratio * model.omega_c_closed_form()
        surrogate = fit_force_surrogate(model)
        out.update(omega_rad_s=omega, surrogate_error=surrogate.max_error,
                   surrogate=surrogate.describe())
        check = periodic_state_check(model, omega, n_particles=task.n_particles,
                                     duration_s=task.duration_s, dt_s=task.dt_s,
                                     save_every=task.save_every, seed=task.seed, surrogate=surrogate)
        out.update(predicted_growth_per_s=check.predicted_growth_per_s,
                   predicted_var_m2=check.predicted_variance_m2.tolist(),
                   survival=check.simulated.survival_fraction,
                   simulated_var_m2=check.simulated.variance_m2.tolist(),
                   sigma_var_m2=check.simulated.sigma_m2.tolist())
    except (SaddlectlError, ArithmeticError) as exc:
        out["status"] = PointStatus.FAILED.describe(str(exc).splitlines()[0])
    return out


def case_label(case) -> str:
    """Task key of a Monte Carlo case: ``<aperture|unclipped>/<polarization>/f0=<f0>/<Omega/Omega_c>``."""
    return (f"{'aperture' if case.aperture else 'unclipped'}/{case.polarization}/"
            f"f0={case.filling_factor:g}/{case.omega_ratio:g}")


def monte_carlo_variables(ctx, base_setup: str, monte_carlo) -> tuple[dict, dict]:
    """The Monte Carlo cases through ``ctx.map``: their ``mc_`` dataset variables and coordinate.

    Parameters
    ----------
    ctx : StudyContext
    base_setup : str
        JSON of the study's setup (vectorial focus, gradient force only).
    monte_carlo : MonteCarloParams
        The kind's ``monte_carlo`` parameters (``cases``, ``n_particles``, ``duration_s``,
        ``dt_s``, ``save_every``); case i has the seed 1500 + i.
    """
    mc = monte_carlo
    tasks = {case_label(c): LensMonteCarloTask(
        base_setup, c.aperture, c.filling_factor, c.polarization, c.omega_ratio, mc.n_particles,
        mc.duration_s, mc.dt_s, mc.save_every, 1500 + i) for i, c in enumerate(mc.cases)}
    data = gather_variables(ctx.map(lens_monte_carlo, tasks, desc="Monte Carlo cases"), list(tasks),
                            MONTE_CARLO_FIELDS, dims=("mc_case",), sizes={"mc_case": len(tasks), "axis": 3},
                            prefix="mc_")
    return data, {"mc_case": ("mc_case", list(tasks), {"units": "1"})}


def window_variables(ctx, base_setup: str, numerical_apertures) -> tuple[dict, dict]:
    """The lens window at each NA through ``ctx.map``: its dataset variables and coordinate."""
    tasks = {f"{na:g}": WindowTask(base_setup, na) for na in numerical_apertures}
    return (gather_variables(ctx.map(window_task, tasks, desc="lens windows"), list(tasks), WINDOW_FIELDS,
                             dims=("window_na",)),
            {"window_na": ("window_na", np.array(numerical_apertures, float), {"units": "1"})})
