"""Task functions of the stability maps: Floquet multipliers of the lab-frame saddle over a grid of two
parameters, their grids and setup checks.

A map sweeps two parameters, each either a study parameter -- ``omega_ratio`` (the mean rotation
rate in units of the closed-form Omega_c of the reference setup) or ``omega`` (rad/s) -- or any
numeric setup value by its dotted key (``gas.pressure``, ``beam.ellipticity``,
``modulation.rotation_frequency``, ``laser.power``...). Every grid point is a validated setup
(:func:`point_setup`) and a mean rotation rate; its Floquet analysis is
:func:`saddlectl.stability.lab_frame.lab_frame_system` + :meth:`PeriodicLinearModel.floquet`.

The grid is cut into *columns* (one value of the first parameter, all values of the second), which
are the tasks given to an executor (:mod:`saddlectl.studies.executors`) as typed payloads
(:class:`MapColumn`, sharing one :class:`MapGrid`): put the parameter that changes the physics
(pressure, radius...) first, so that a column builds one :class:`~saddlectl.model.TrapModel`;
ellipticity and modulation values do not need a new one. A point that fails (invalid setup, no
common period, solver failure) gets a status message and NaN values instead of stopping the map.

The optional Monte Carlo check (:func:`map_monte_carlo`, payload :class:`MapPoint`) runs
:func:`saddlectl.verification.monte_carlo.monte_carlo_point` at a coarse sub-grid and records the
fraction of particles that stay within the escape radius over a given time and of those that end
near the equilibrium (linear stability is about the latter). The point's drive (rotation and power
modulation, :meth:`~saddlectl.drive.Drive.from_setup`, the exact theta(t) of the Floquet analysis)
and its ellipticity are passed to the simulator, whose plant has both; like the Floquet analysis,
it has no technical noise.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from saddlectl.config.loading import validate_setup
from saddlectl.config.schema import Setup, setup_value_unit
from saddlectl.config.units import to_si, unit_registry
from saddlectl.errors import ConfigError, PointStatus, SaddlectlError, show_value
from saddlectl.studies.param_checks import OMEGA_RATIO_MAX
from saddlectl.studies.payloads import model_of
from saddlectl.studies.task_fields import FieldSpec

__all__ = [
    "COLUMN_FIELDS",
    "DYNAMIC_KEYS",
    "REFERENCE_FIELDS",
    "STUDY_PARAMETERS",
    "MapAxis",
    "MapColumn",
    "MapGrid",
    "MapPoint",
    "ReferencePoint",
    "check_grid_setups",
    "evaluate_column",
    "map_axis",
    "map_monte_carlo",
    "point_setup",
    "reference_point",
    "structural_setup",
]

#: study parameters that a map can sweep, with their units
STUDY_PARAMETERS = {"omega_ratio": "1", "omega": "rad/s"}
#: setup values that change only the time dependence, not the TrapModel
DYNAMIC_KEYS = ("beam.ellipticity", "modulation.rotation_depth", "modulation.rotation_frequency",
                "modulation.power_depth", "modulation.power_frequency")


@dataclass(frozen=True)
class MapAxis:
    """One swept parameter.

    Attributes
    ----------
    param : str
        ``omega_ratio``, ``omega`` or a dotted setup key.
    values : tuple of float
        Grid values in SI units (``omega_ratio`` dimensionless, ``omega`` rad/s).
    scale : {"linear", "log"}
        Spacing (for the figure's axis).
    units : str
        SI unit of the values.
    """

    param: str
    values: tuple[float, ...]
    scale: str
    units: str

    @property
    def dim(self) -> str:
        """Dimension name of the dataset: the parameter with dots replaced by underscores."""
        return self.param.replace(".", "_")

    @property
    def is_omega(self) -> bool:
        """True if the axis sweeps the rotation rate (``omega_ratio`` or ``omega``)."""
        return self.param in STUDY_PARAMETERS

    @property
    def is_setup(self) -> bool:
        """True if the axis sweeps a setup value (a dotted key)."""
        return not self.is_omega


def parameter_units(param: str) -> str:
    """SI unit of a map parameter; :class:`ConfigError` if it cannot be swept."""
    if param in STUDY_PARAMETERS:
        return STUDY_PARAMETERS[param]
    try:
        return setup_value_unit(param)
    except KeyError as exc:
        raise ConfigError(f"{exc.args[0]}; a map sweeps omega_ratio, omega or a numeric setup "
                          "value such as gas.pressure or beam.ellipticity") from None


@functools.lru_cache(maxsize=4096)
def _cached_setup(base_json: str, overrides: tuple[tuple[str, float], ...]) -> Setup:
    import json

    return validate_setup(json.loads(base_json), dict(overrides), notify=False)


def point_setup(base_json: str, overrides: dict[str, float]) -> Setup:
    """The validated setup of one grid point: the base setup (JSON of a Setup) with SI overrides.

    Raises
    ------
    ConfigError
        The overridden setup is invalid (the message names the key).
    """
    return _cached_setup(base_json, tuple(sorted(overrides.items())))


def structural_setup(setup: Setup) -> Setup:
    """The setup without ellipticity and modulation (what a :class:`TrapModel` depends on)."""
    return setup.model_copy(update={"beam": setup.beam.model_copy(update={"ellipticity": 0.0}),
                                    "modulation": type(setup.modulation)()})


def trap_model(setup: Setup):
    """The :class:`TrapModel` of the structural part of ``setup`` (:func:`model_of`: cached per process)."""
    return model_of(structural_setup(setup).model_dump_json())


def _is_ideal(setup: Setup) -> bool:
    mod = setup.modulation
    return setup.beam.ellipticity == 0 and mod.rotation_depth == 0 and mod.power_depth == 0


@dataclass(frozen=True)
class MapGrid:
    """What every task of one map shares (part of the payloads :class:`MapColumn`, :class:`MapPoint`).

    Attributes
    ----------
    base_setup : str
        JSON of the reference :class:`~saddlectl.config.schema.Setup`.
    x_param, y_param : str
        The swept parameters (``omega_ratio``, ``omega`` or dotted setup keys).
    omega_c_ref_rad_s : float
        Closed-form Omega_c of the reference setup [rad/s] (the unit of ``omega_ratio``).
    omega_rad_s : float
        Mean rotation rate when no parameter is a rotation rate [rad/s].
    frame : {"auto", "lab", "rotating"}
        Frame of the Floquet problem.
    max_multiple : int
        Largest common period in units of the longest one.
    n_intervals : int, optional
        Magnus steps per period of :meth:`PeriodicLinearModel.floquet`; None: a column is computed
        at once by :func:`~saddlectl.stability.floquet_batch` (the same default discretization).
    """

    base_setup: str
    x_param: str
    y_param: str
    omega_c_ref_rad_s: float
    omega_rad_s: float
    frame: str = "auto"
    max_multiple: int = 64
    n_intervals: int | None = None

    def point(self, x_value: float, y_value: float) -> tuple[Setup, float]:
        """The validated setup and the mean rotation rate [rad/s] of one grid point."""
        overrides = {}
        omega = self.omega_rad_s
        for param, value in ((self.x_param, x_value), (self.y_param, y_value)):
            if param == "omega_ratio":
                omega = value * self.omega_c_ref_rad_s
            elif param == "omega":
                omega = value
            else:
                overrides[param] = value
        return point_setup(self.base_setup, overrides), float(omega)


@dataclass(frozen=True)
class MapColumn:
    """Task payload of :func:`evaluate_column`: one value of the first parameter, all of the second.

    Attributes
    ----------
    grid : MapGrid
    x_value : float
        Value of ``grid.x_param`` (SI).
    y_values : tuple of float
        Values of ``grid.y_param`` (SI).
    """

    grid: MapGrid
    x_value: float
    y_values: tuple[float, ...]


#: the fields of :func:`evaluate_column` as dataset variables (their own dimension: the second
#: parameter's, named ``"y"`` here)
COLUMN_FIELDS = {
    "max_abs_multiplier": FieldSpec(("y",), "1", "largest Floquet multiplier modulus over period_s"),
    "growth_rate_per_s": FieldSpec(("y",), "1/s", "largest real part of the Floquet exponents"),
    "stable": FieldSpec(("y",), "1", "every mode decays (growth < -1e-3 gamma/2)", fill=False),
    "period_s": FieldSpec(("y",), "s", "period of A(t)"),
    "omega_rad_s": FieldSpec(("y",), "rad/s", "mean rotation rate"),
    "frame": FieldSpec(("y",), "1", "frame of the Floquet problem", fill=""),
    "status": FieldSpec(("y",), "1", fill=""),
}


def evaluate_column(column: MapColumn) -> dict:
    """Floquet analysis of one column of a map (the task function of a map).

    Parameters
    ----------
    column : MapColumn

    Returns
    -------
    dict
        Lists over ``y_values``: ``growth_rate_per_s``, ``max_abs_multiplier``, ``stable``,
        ``period_s``, ``omega_rad_s``, ``frame``, ``status`` (a :class:`~saddlectl.errors.PointStatus`
        text: ``"ok"`` or ``"failed: <error>"``).
    """
    from saddlectl.stability.floquet_analysis import floquet_batch
    from saddlectl.stability.lab_frame import Drive, lab_frame_system

    grid = column.grid
    n = len(column.y_values)
    growth, max_abs = np.full(n, math.nan), np.full(n, math.nan)
    stable = np.zeros(n, dtype=bool)
    period, omegas = np.full(n, math.nan), np.full(n, math.nan)
    frames, status = [""] * n, [PointStatus.OK.describe()] * n
    systems: dict[int, Any] = {}
    models: dict[int, Any] = {}  # per setup object of this column (point_setup caches them)
    for j, value_y in enumerate(column.y_values):
        try:
            setup, omega = grid.point(column.x_value, value_y)
            if id(setup) not in models:
                models[id(setup)] = (setup, trap_model(setup))
            # the model is the structural part: ellipticity and drive are given here
            model = models[id(setup)][1]
            systems[j] = lab_frame_system(model, omega, ellipticity=setup.beam.ellipticity,
                                          modulation=Drive.from_setup(setup, omega),
                                          frame=grid.frame, max_multiple=grid.max_multiple)
            period[j], omegas[j], frames[j] = systems[j].period_s, omega, systems[j].frame
        except _POINT_ERRORS as exc:
            status[j] = _failure(exc)
    options = {} if grid.n_intervals is None else {"n_intervals": grid.n_intervals}
    if systems and not options:
        try:
            batch = floquet_batch(list(systems.values()))
            for j, (g, a, st) in zip(systems, zip(batch.growth_rate_per_s, batch.max_abs_multiplier,
                                                  batch.stable, strict=True), strict=True):
                growth[j], max_abs[j], stable[j] = g, a, st
            systems = {}
        except _POINT_ERRORS:
            pass  # find the failing points one by one below
    for j, system in systems.items():
        try:
            result = system.floquet(**options)
            growth[j], max_abs[j] = result.growth_rate_per_s, result.max_abs_multiplier
            stable[j] = result.stable
        except _POINT_ERRORS as exc:
            status[j] = _failure(exc)
    failed = np.array([PointStatus.of(s) is not PointStatus.OK for s in status], dtype=bool)
    for array in (growth, max_abs, period, omegas):
        array[failed] = math.nan
    stable[failed] = False
    return {"growth_rate_per_s": growth.tolist(), "max_abs_multiplier": max_abs.tolist(),
            "stable": stable.tolist(), "period_s": period.tolist(), "omega_rad_s": omegas.tolist(),
            "frame": [f if not fail else "" for f, fail in zip(frames, failed, strict=True)],
            "status": status}


_POINT_ERRORS = (SaddlectlError, np.linalg.LinAlgError, ArithmeticError)


def _failure(exc: BaseException) -> str:
    message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return PointStatus.FAILED.describe(message)


@dataclass(frozen=True)
class ReferencePoint:
    """Task payload of :func:`reference_point`: one setup of a map's reference curve.

    Attributes
    ----------
    base_setup : str
        JSON of a Setup.
    overrides : tuple of (str, float)
        Dotted setup keys and their SI values.
    """

    base_setup: str
    overrides: tuple[tuple[str, float], ...] = ()


#: the fields of :func:`reference_point` as dataset variables (``ideal``: ``ideal_trap``)
REFERENCE_FIELDS = {
    "omega_c_closed_form_rad_s": FieldSpec(
        (), "rad/s", "closed-form Omega_c (focal stiffnesses, gamma), ideal trap"),
    "omega_c_linearised_rad_s": FieldSpec(
        (), "rad/s", "boundary of the rotating-frame linearization at z_eq, ideal trap"),
    "ideal_trap": FieldSpec((), "1", "no ellipticity and no modulation: the closed form applies",
                            fill=False),
}


def reference_point(point: ReferencePoint) -> dict:
    """Ideal-trap stability boundaries of one setup (a task function of a map's reference curve).

    Parameters
    ----------
    point : ReferencePoint

    Returns
    -------
    dict
        ``omega_c_closed_form_rad_s`` (closed form, focal stiffnesses and gamma),
        ``omega_c_linearised_rad_s`` (rotating-frame eigenvalues of the full linearization at z_eq),
        both of the setup without ellipticity and modulation [rad/s] (NaN on failure), and
        ``ideal_trap`` (the setup has neither).
    """
    try:
        setup = point_setup(point.base_setup, dict(point.overrides))
        model = trap_model(setup)
        return {"omega_c_closed_form_rad_s": float(model.omega_c_closed_form()),
                "omega_c_linearised_rad_s": float(model.omega_c_numerical()),
                "ideal_trap": _is_ideal(setup)}
    except SaddlectlError:
        return {"omega_c_closed_form_rad_s": math.nan, "omega_c_linearised_rad_s": math.nan,
                "ideal_trap": False}


# ------------------------------------------------------------------------------------- Monte Carlo
@dataclass(frozen=True)
class MapPoint:
    """Task payload of :func:`map_monte_carlo`: one point of a map's Monte Carlo sub-grid.

    Attributes
    ----------
    grid : MapGrid
    x_value, y_value : float
        The point's parameter values (SI).
    seed : int
        Drawn from the point's spawned :class:`numpy.random.SeedSequence`.
    n_particles : int
    duration_s, dt_s : float
        Simulated time and integrator step [s].
    plant : {"full", "linear"}
    center_radius_waists : float
        "At the centre": final distance from the equilibrium below this many waists.
    """

    grid: MapGrid
    x_value: float
    y_value: float
    seed: int
    n_particles: int
    duration_s: float
    dt_s: float
    plant: str = "full"
    center_radius_waists: float = 0.1


def map_monte_carlo(point: MapPoint) -> dict:
    """Survival fraction of the nonlinear stochastic simulator at one map point (a task function).

    Parameters
    ----------
    point : MapPoint

    Returns
    -------
    dict
        ``survival_fraction``: particles still within the simulator's escape radius (3 w0) at the
        end; ``center_fraction``: particles within ``center_radius_waists * w0`` of the
        equilibrium at the end (what linear stability of the equilibrium predicts; a particle can
        also stay bounded off-centre by nonlinear forces, e.g. on a ring or in a bright lobe);
        both NaN unless ``status == "ok"`` (otherwise ``"failed: ..."``, a
        :class:`~saddlectl.errors.PointStatus` text).

    Notes
    -----
    :func:`saddlectl.verification.monte_carlo.monte_carlo_point` with the point's whole drive --
    rotation modulation with its exact theta(t), power modulation -- and its lab-fixed
    ellipticity, on the :class:`~saddlectl.model.TrapModel` of the structural setup; like the
    Floquet analysis it compares with, it has no technical noise.
    """
    from saddlectl.drive import Drive
    from saddlectl.verification.monte_carlo import monte_carlo_point

    try:
        setup, omega = point.grid.point(point.x_value, point.y_value)
        # the model is the structural part: the drive and the ellipticity are given here
        model = trap_model(setup)
        check = monte_carlo_point(
            model, omega=Drive.from_setup(setup, omega), duration_s=point.duration_s,
            dt_s=point.dt_s, n_particles=point.n_particles, seed=point.seed, plant=point.plant,
            ellipticity=setup.beam.ellipticity, technical_noise=False,
            center_radius_m=point.center_radius_waists * model.beam.waist_m)
        return {"survival_fraction": check.survival_fraction, "center_fraction": check.center_fraction,
                "status": PointStatus.OK.describe()}
    except (SaddlectlError, ArithmeticError) as exc:
        return {"survival_fraction": math.nan, "center_fraction": math.nan, "status": _failure(exc)}


def subgrid_indices(n: int, count: int) -> np.ndarray:
    """``count`` indices spread evenly over ``range(n)`` (ends included), unique and sorted."""
    if n <= 0 or count <= 0:
        return np.zeros(0, dtype=int)
    return np.unique(np.round(np.linspace(0, n - 1, min(count, n))).astype(int))


def grid_values(start: float, stop: float, num: int, scale: str) -> np.ndarray:
    """``num`` values from ``start`` to ``stop`` (SI), evenly spaced (``linear``) or in ratio (``log``)."""
    if scale == "log":
        if start <= 0 or stop <= 0:
            raise ConfigError(f"a log grid needs positive ends, got {show_value(start)} and "
                              f"{show_value(stop)}")
        return np.geomspace(start, stop, num)
    return np.linspace(start, stop, num)


def as_sequence(values: Sequence[float]) -> tuple[float, ...]:
    """Tuple of floats (helper for task items)."""
    return tuple(float(v) for v in values)


def summarize_status(status: np.ndarray) -> dict[str, Any]:
    """Counts of ok and failed points (:class:`~saddlectl.errors.PointStatus` texts), with the first
    failure message."""
    flat = np.asarray(status, dtype=object).ravel()
    failed = [s for s in flat if PointStatus.of(s) is not PointStatus.OK]
    return {"n_points": int(flat.size), "n_failed": len(failed),
            "first_failure": failed[0] if failed else None}


# ------------------------------------------------------------------------- grids and their setups
def map_axis(param: str, *, start=None, stop=None, num: int = 21, scale: str = "linear",
             values=None) -> MapAxis:
    """The grid of one swept parameter in SI units.

    Parameters
    ----------
    param : str
        ``omega_ratio``, ``omega`` [rad/s] or a dotted numeric setup key.
    start, stop : float or str, optional
        Ends of the grid (SI numbers, or strings with units for a setup key).
    num : int
        Number of grid values between ``start`` and ``stop``.
    scale : {"linear", "log"}
        Spacing of the grid.
    values : sequence of float or str, optional
        An explicit grid instead of ``start``/``stop``.

    Raises
    ------
    ValueError
        One line (the parameter model turns it into the key's error): an unknown parameter, both or
        neither of ``values`` and ``start``/``stop``, a value with a wrong unit, non-finite, negative
        or repeated values, a rotation rate beyond ``OMEGA_RATIO_MAX``.
    """
    try:
        units = parameter_units(param)
    except ConfigError as exc:
        raise ValueError(f"param {exc}") from None

    def si(value, what):
        if isinstance(value, str) and param not in STUDY_PARAMETERS:
            dimension = str(unit_registry().Unit(units).dimensionality) if units != "1" else "[]"
            return to_si(value, dimension, units, key=what)
        if isinstance(value, str):
            raise ValueError(f"{what}: got {show_value(value)}, {param} takes plain numbers ({units})")
        return float(value)

    try:
        if values is not None:
            if start is not None or stop is not None:
                raise ValueError("give either values or start/stop, not both")
            grid = np.array([si(v, "values") for v in values])
        else:
            if start is None or stop is None:
                raise ValueError("give start and stop (or values)")
            grid = grid_values(si(start, "start"), si(stop, "stop"), num, scale)
    except ConfigError as exc:
        raise ValueError(str(exc)) from None
    if not np.all(np.isfinite(grid)):
        raise ValueError("grid values must be finite")
    if param in STUDY_PARAMETERS and np.any(grid < 0):
        raise ValueError(f"{param} must be >= 0")
    if param == "omega_ratio" and np.any(grid > OMEGA_RATIO_MAX):
        raise ValueError(f"omega_ratio must be <= {OMEGA_RATIO_MAX:g}, got up to {grid.max():.6g}")
    if np.unique(grid).size != grid.size:
        raise ValueError("grid values must be distinct (start = stop needs num = 1)")
    return MapAxis(param, as_sequence(grid), scale, units)


def check_grid_setups(axes: dict[str, Any], setup_data: dict) -> None:
    """Every grid value of a setup axis must give a valid setup (checked before computing).

    Each value of one axis is validated together with the first and the last value of the other
    (the perimeter of the grid: constraints that couple two setup keys, such as a modulation depth
    needing a frequency, are seen too); the ends are checked first, so the error names ``start`` or
    ``stop`` when they are the cause. An ``omega`` axis must stay below ``OMEGA_RATIO_MAX`` Omega_c.

    Parameters
    ----------
    axes : dict of str to AxisParams
        ``{"x": ..., "y": ...}``: the axes' parameters (``param``, ``values``, ``axis()``).
    setup_data : dict
        The setup as validated.

    Raises
    ------
    ConfigError
        ``params.<axis>.<start|stop|values.i|num (grid value i)>: ...`` naming the value refused.
    """
    from saddlectl.model import TrapModel

    grids = {name: spec.axis().values for name, spec in axes.items()}
    for name, spec in axes.items():
        if spec.param == "omega":
            omega_c = TrapModel(validate_setup(setup_data, notify=False)).omega_c_closed_form()
            if max(grids[name]) > OMEGA_RATIO_MAX * omega_c:
                raise ConfigError(f"params.{name}: omega up to {max(grids[name]):.6g} rad/s, expected "
                                  f"at most {OMEGA_RATIO_MAX:g} Omega_c = "
                                  f"{OMEGA_RATIO_MAX * omega_c:.6g} rad/s")
    setup_axes = [n for n, spec in axes.items() if spec.param not in STUDY_PARAMETERS]
    for name in setup_axes:
        spec, values = axes[name], grids[name]
        other = next((n for n in setup_axes if n != name), None)
        partners = [{}] if other is None else [
            {axes[other].param: grids[other][k]} for k in dict.fromkeys([0, -1])]
        last = len(values) - 1
        for i in dict.fromkeys([0, last, *range(len(values))]):
            for partner in partners:
                try:
                    validate_setup(setup_data, {spec.param: values[i], **partner}, notify=False)
                except ConfigError as exc:
                    raise ConfigError(f"{_grid_key(name, spec, i, last)}: {spec.param} = "
                                      f"{values[i]:.6g}{_partner_text(partner)} is outside the "
                                      f"setup's allowed range ({exc})") from None


def _grid_key(name: str, spec, i: int, last: int) -> str:
    if spec.values is not None:
        return f"params.{name}.values.{i}"
    return f"params.{name}." + ("start" if i == 0 else "stop" if i == last else f"num (grid value {i})")


def _partner_text(partner: dict) -> str:
    return "".join(f" with {k} = {v:.6g}" for k, v in partner.items())
