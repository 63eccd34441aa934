"""Sampled LQG designs that minimise the quanta of the normal modes, and what they reach.

A design is named ``family/state_weight/input_weight``: the family is the periodic lab-frame
design (:func:`~saddlectl.control.sampled.design_periodic_lqg`) or the time-invariant
rotating-frame one at the same sample rate (:func:`~saddlectl.control.sampled.design_sampled_lti_lqg`);
the state weight ``occupation`` counts the quanta of the three modes
(:func:`~saddlectl.quantum.heating.occupation_weight` times hbar Omega) and ``energy`` is
:func:`~saddlectl.control.lqg.energy_weights`; the input weight is ``R = w / (m Omega^2) I``.
:func:`point_occupations` predicts, for each design at one setup, the occupation of each normal
mode from the exact closed-loop covariance on the periodic sampled plant (turned into the rotating
frame and averaged over the stored samples), beside the conditional-state floor that no feedback
goes below (:func:`~saddlectl.quantum.heating.conditional_occupations`).

Over a grid of gas pressure x total detection efficiency (the ``ground_state`` study),
:func:`column_occupations` evaluates every efficiency of one pressure (a point that fails gets
NaN and its status), :class:`OccupationGrid` holds the columns, picks the best design per mode and
snaps points to the grid, and :func:`region_below` says where an occupation is below a target.

The floor is a bound, not a target: even the cheapest-control LQG for the occupation cost stays
above it by a margin that grows with Gamma_tot / nu (large for the axial mode of the paper's setup,
whose recoil heating rate exceeds its frequency). The continuous-time LTI design is not a
candidate: with cheap control its closed loop has rates no sampled controller follows; the sampled
LTI design is its exact implementation at the sample rate.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import constants as sc

from saddlectl.config.loading import apply_overrides, validate
from saddlectl.config.schema import Setup
from saddlectl.control import sampled
from saddlectl.errors import PointStatus, SaddlectlError
from saddlectl.frames import inverse_frame_transform
from saddlectl.quantum.heating import conditional_occupations, mode_heating_rates, occupation_weight
from saddlectl.quantum.normal_modes import MODE_NAMES, normal_modes
from saddlectl.results import dataset_variable as _var

__all__ = ["DESIGN_FAMILIES", "STATE_WEIGHTS", "ColumnOccupations", "GridColumn", "OccupationGrid",
           "PointOccupations", "Region", "axis_efficiencies", "column_occupations", "design_names",
           "failure_line", "grid_point_setup", "lowest_occupations", "lowest_point",
           "lowest_total_design", "occupation_design", "point_occupations", "region_below",
           "rotating_covariance"]

#: the sampled design families: periodic LQG and the LTI design run on the periodic plant
DESIGN_FAMILIES = ("periodic", "lti")
#: the state weights: the quanta of the normal modes, or the energy
STATE_WEIGHTS = ("occupation", "energy")
#: the errors that make a design or a grid point fail (recorded in its status)
_FAILURES = (SaddlectlError, ArithmeticError, np.linalg.LinAlgError)


def design_names(families, state_weights, input_weights) -> list[str]:
    """``family/state_weight/input_weight`` of every combination (the order of the arguments)."""
    return [f"{f}/{s}/{w:g}" for f in families for s in state_weights for w in input_weights]


def axis_efficiencies(eta: float, setup_efficiencies, how: str) -> tuple[float, float, float]:
    """Detection efficiencies (x, y, z) for total efficiency ``eta``.

    ``how="equal"``: eta on every axis; ``"scaled"``: the setup's ratios,
    ``eta_i = eta * eta_i,setup / max(eta_setup)``.
    """
    if how == "equal":
        return (float(eta),) * 3
    ref = np.asarray(setup_efficiencies, float)
    return tuple(float(v) for v in eta * ref / ref.max())


def occupation_design(model, modes, omega_rad_s: float, sample_rate_hz: float, name: str):
    """The sampled LQG design of a name ``family/state_weight/input_weight`` (module docstring).

    Parameters
    ----------
    model : TrapModel
    modes : NormalModes
        The normal modes at ``omega_rad_s`` (for the ``occupation`` weight).
    omega_rad_s : float
        Rotation rate [rad/s].
    sample_rate_hz : float
        Controller sample rate [Hz].
    name : str

    Returns
    -------
    SampledLqgDesign
    """
    family, weight, w = name.split("/")
    q = None
    if weight == "occupation":  # hbar Omega per quantum: joules, comparable with energy_weights
        q = sc.hbar * omega_rad_s * occupation_weight(modes)
    r = float(w) * np.eye(3) / (model.mass_kg * omega_rad_s**2)
    build = sampled.design_periodic_lqg if family == "periodic" else sampled.design_sampled_lti_lqg
    return build(model, omega_rad_s, sample_rate_hz, Q=q, R=r)


def rotating_covariance(design) -> np.ndarray:
    """Predicted rotating-frame covariance of ``x' = (r', v')`` averaged over the stored samples."""
    t_inv = inverse_frame_transform(design.plant.thetas_rad, design.plant.omega_rad_s)
    return (t_inv @ design.state_covariance @ np.swapaxes(t_inv, 1, 2)).mean(axis=0)


@dataclass(frozen=True)
class PointOccupations:
    """What the designs reach at one setup (:func:`point_occupations`).

    Attributes
    ----------
    occupation : ndarray (n_designs, 3)
        Predicted occupation per design and normal mode (NaN for a design that failed).
    floor, weak_floor, weak_parameter : ndarray (3,)
        Conditional-state floor, its weak-measurement formula and the parameter of that formula.
    gas_heating : ndarray (3,)
        Gas heating rate per mode [quanta/s].
    status : str
        ``ok``, or which designs failed and why.
    """

    occupation: np.ndarray
    floor: np.ndarray
    weak_floor: np.ndarray
    weak_parameter: np.ndarray
    gas_heating: np.ndarray
    status: str


def point_occupations(model, omega_rad_s: float, sample_rate_hz: float, names) -> PointOccupations:
    """Occupations of the named designs and the floors at one setup.

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Rotation rate [rad/s].
    sample_rate_hz : float
        Controller sample rate [Hz].
    names : sequence of str
        Design names (module docstring).

    Returns
    -------
    PointOccupations

    Raises
    ------
    SaddlectlError, ArithmeticError, numpy.linalg.LinAlgError
        The setup has no normal modes or floor (a design that fails is recorded in ``status``).
    """
    from saddlectl.physics import noise

    modes = normal_modes(model, omega_rad_s)
    thermal = noise.thermal_force_psd(model.mass_kg, model.damping_rate_per_s, model.temperature_K)
    a, _ = model.rotating_frame_matrices(omega_rad_s)
    floor = conditional_occupations(
        modes, force_psd_N2_s=model.force_psd_two_sided,
        imprecision_psd_m2_s=model.imprecision_psd_two_sided, state_matrix=a)
    occ, failed = [], []
    for name in names:
        try:
            occ.append(modes.occupations(rotating_covariance(
                occupation_design(model, modes, omega_rad_s, sample_rate_hz, name))))
        except _FAILURES as exc:
            occ.append(np.full(3, math.nan))
            failed.append(f"{name}: {failure_line(exc)}")
    return PointOccupations(
        occupation=np.array(occ), floor=floor.occupations,
        weak_floor=floor.weak_measurement_occupations,
        weak_parameter=floor.weak_measurement_parameter,
        gas_heating=mode_heating_rates(modes, thermal),
        status=(PointStatus.FAILED.describe("designs " + "; ".join(failed)) if failed
                else PointStatus.OK.describe()))


def lowest_occupations(occupation, names) -> tuple[np.ndarray, np.ndarray]:
    """The lowest occupation of each mode over the designs, and the design that reaches it.

    Parameters
    ----------
    occupation : ndarray (..., n_designs, 3)
        Predicted occupations (NaN for a design that failed).
    names : sequence of str
        The designs' names (``n_designs``).

    Returns
    -------
    lowest : ndarray (..., 3)
        NaN where every design failed.
    design : ndarray of str (..., 3)
        The name of the best design per mode ("" where every design failed).
    """
    occ = np.asarray(occupation, float)
    with np.errstate(invalid="ignore"):
        finite = np.isfinite(occ)
        best_idx = np.argmin(np.where(finite, occ, np.inf), axis=-2)
        best = np.where(finite.any(axis=-2), np.take_along_axis(
            occ, best_idx[..., None, :], axis=-2)[..., 0, :], np.nan)
    best_name = np.where(finite.any(axis=-2), np.array(names, dtype=object)[best_idx], "")
    return best, best_name.astype(str)


def lowest_total_design(occupation, names) -> str:
    """The design of lowest total occupation over the three modes ("" if none has all three).

    Parameters
    ----------
    occupation : ndarray (n_designs, 3)
    names : sequence of str
    """
    occ = np.asarray(occupation, float)
    total = np.where(np.all(np.isfinite(occ), axis=1), np.nansum(occ, axis=1), np.inf)
    return names[int(np.argmin(total))] if np.isfinite(total).any() else ""


def failure_line(exc: BaseException) -> str:
    """``Type: first line`` of an exception (at most 300 characters), for a status."""
    return f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"[:300]


# ------------------------------------------------------------------------------------------------
# the pressure x efficiency grid
# ------------------------------------------------------------------------------------------------


def grid_point_setup(setup_data: Mapping, *, pressure_Pa: float, efficiencies) -> Setup:
    """The setup ``setup_data`` at gas pressure ``pressure_Pa`` [Pa] and detection efficiencies
    ``efficiencies`` (x, y, z), validated.

    Raises
    ------
    ConfigError
        The overridden setup is not valid (the message names the key).
    """
    over = {"gas.pressure": float(pressure_Pa)}
    over.update({f"detection.efficiency.{a}": float(e) for a, e in zip("xyz", efficiencies,
                                                                       strict=True)})
    return validate(Setup, apply_overrides(dict(setup_data), over))


@dataclass(frozen=True)
class ColumnOccupations:
    """:func:`point_occupations` at every efficiency of one pressure (:func:`column_occupations`).

    Attributes
    ----------
    occupation : ndarray (n_efficiency, n_designs, 3)
        Predicted occupation per efficiency, design and normal mode (NaN where it failed).
    floor, weak_floor, weak_parameter : ndarray (n_efficiency, 3)
        :class:`PointOccupations` floors per efficiency.
    gas_heating : ndarray (3,)
        Gas heating rate per mode [quanta/s] (from the first efficiency: it does not depend on it;
        NaN if that point failed).
    status : tuple of str
        :class:`~saddlectl.errors.PointStatus` text per efficiency.
    """

    occupation: np.ndarray
    floor: np.ndarray
    weak_floor: np.ndarray
    weak_parameter: np.ndarray
    gas_heating: np.ndarray
    status: tuple[str, ...]

    def as_record(self) -> dict:
        """The column as JSON-able lists (a task result; :meth:`OccupationGrid.from_columns`)."""
        return {"occupation": self.occupation.tolist(), "floor": self.floor.tolist(),
                "weak_floor": self.weak_floor.tolist(),
                "weak_parameter": self.weak_parameter.tolist(), "status": list(self.status),
                "gas_heating": self.gas_heating.tolist()}


@dataclass(frozen=True)
class GridColumn:
    """One pressure of the grid at every efficiency: what :func:`column_occupations` evaluates.

    Attributes
    ----------
    setup_json : str
        The setup's data as JSON text (each point validated with its overrides,
        :func:`grid_point_setup`).
    omega_rad_s : float
        Rotation rate [rad/s].
    sample_rate_hz : float
        Controller sample rate [Hz].
    pressure_Pa : float
        Gas pressure [Pa].
    efficiencies : tuple of (float, float, float)
        Detection efficiencies (x, y, z) per point (:func:`axis_efficiencies`).
    designs : tuple of str
        Design names (module docstring).
    """

    setup_json: str
    omega_rad_s: float
    sample_rate_hz: float
    pressure_Pa: float
    efficiencies: tuple[tuple[float, float, float], ...]
    designs: tuple[str, ...]


def column_occupations(column: GridColumn) -> ColumnOccupations:
    """The named designs and floors at every efficiency of one pressure.

    A point whose setup, modes or floor fail gets NaN and a ``failed`` status naming the error
    (:func:`failure_line`); a design that fails is named in the status of its point
    (:func:`point_occupations`).

    Parameters
    ----------
    column : GridColumn

    Returns
    -------
    ColumnOccupations
    """
    from saddlectl.model import TrapModel

    setup_data, names = json.loads(column.setup_json), column.designs
    n = len(column.efficiencies)
    occupation = np.full((n, len(names), 3), math.nan)
    floor, weak, weak_par = (np.full((n, 3), math.nan) for _ in range(3))
    gas_heating, status = np.full(3, math.nan), []
    for k, eff in enumerate(column.efficiencies):
        try:
            point = point_occupations(TrapModel(grid_point_setup(
                setup_data, pressure_Pa=column.pressure_Pa, efficiencies=eff)),
                column.omega_rad_s, column.sample_rate_hz, names)
        except _FAILURES as exc:
            status.append(PointStatus.FAILED.describe(failure_line(exc)))
            continue
        if k == 0:
            gas_heating = point.gas_heating
        occupation[k], floor[k], weak[k] = point.occupation, point.floor, point.weak_floor
        weak_par[k] = point.weak_parameter
        status.append(point.status)
    return ColumnOccupations(occupation=occupation, floor=floor, weak_floor=weak,
                             weak_parameter=weak_par, gas_heating=gas_heating, status=tuple(status))


@dataclass(frozen=True)
class OccupationGrid:
    """The designs over pressure x detection efficiency (:meth:`from_columns`).

    Attributes
    ----------
    pressures_Pa : ndarray (n_pressure,)
        Gas pressures [Pa].
    efficiencies : ndarray (n_efficiency,)
        Total detection efficiencies eta.
    names : tuple of str
        The designs (module docstring).
    occupation : ndarray (n_pressure, n_efficiency, n_designs, 3)
        Predicted occupation per point, design and normal mode (NaN where it failed).
    floor, weak_floor, weak_parameter : ndarray (n_pressure, n_efficiency, 3)
        The floors of :class:`PointOccupations` per point.
    gas_heating : ndarray (n_pressure, 3)
        Gas heating rate per pressure and mode [quanta/s].
    status : ndarray of str (n_pressure, n_efficiency)
        :class:`~saddlectl.errors.PointStatus` text per point.
    """

    pressures_Pa: np.ndarray
    efficiencies: np.ndarray
    names: tuple[str, ...]
    occupation: np.ndarray
    floor: np.ndarray
    weak_floor: np.ndarray
    weak_parameter: np.ndarray
    gas_heating: np.ndarray
    status: np.ndarray

    @classmethod
    def from_columns(cls, columns: Sequence[ColumnOccupations | Mapping | str], *, pressures_Pa,
                     efficiencies, names) -> OccupationGrid:
        """Assemble the columns of every pressure.

        Parameters
        ----------
        columns : sequence of ColumnOccupations, Mapping or str
            Per pressure: its :func:`column_occupations` (or that :meth:`ColumnOccupations.as_record`),
            or the status text of every point of a column that could not be evaluated (NaN).
        pressures_Pa, efficiencies : array_like
            The grid's axes [Pa], [1].
        names : sequence of str
            The designs.

        Returns
        -------
        OccupationGrid
        """
        p, eta = np.asarray(pressures_Pa, float), np.asarray(efficiencies, float)
        shape = (p.size, eta.size)
        occupation = np.full((*shape, len(names), 3), math.nan)
        floor, weak, weak_par = (np.full((*shape, 3), math.nan) for _ in range(3))
        gas_heating = np.full((p.size, 3), math.nan)
        status = np.full(shape, "", dtype=object)
        for i, col in enumerate(columns):
            if isinstance(col, str):
                status[i, :] = col
                continue
            if isinstance(col, ColumnOccupations):
                col = col.as_record()
            occupation[i], floor[i], weak[i] = col["occupation"], col["floor"], col["weak_floor"]
            weak_par[i], gas_heating[i], status[i, :] = (col["weak_parameter"], col["gas_heating"],
                                                         col["status"])
        return cls(pressures_Pa=p, efficiencies=eta, names=tuple(names), occupation=occupation,
                   floor=floor, weak_floor=weak, weak_parameter=weak_par, gas_heating=gas_heating,
                   status=status.astype(str))

    def lowest(self) -> tuple[np.ndarray, np.ndarray]:
        """:func:`lowest_occupations` at every point: (n_pressure, n_efficiency, 3) each."""
        return lowest_occupations(self.occupation, self.names)

    def nearest(self, pressure_Pa: float, efficiency: float) -> tuple[int, int]:
        """Indices (pressure, efficiency) of the grid point nearest in log to the given one."""
        return (int(np.argmin(np.abs(np.log(self.pressures_Pa) - math.log(pressure_Pa)))),
                int(np.argmin(np.abs(np.log(self.efficiencies) - math.log(efficiency)))))

    def lowest_total_design(self, i: int, k: int) -> str:
        """:func:`lowest_total_design` at grid point (i, k) ("" if no design has all three modes)."""
        return lowest_total_design(self.occupation[i, k], self.names)

    def variables(self) -> dict[str, tuple]:
        """The grid as dataset variables, ``{name: (dims, values, {"units": ...})}``.

        Dimensions ``pressure_Pa``, ``efficiency``, ``design`` and ``mode`` (their coordinates:
        :meth:`coordinates`): ``occupation`` per design, ``min_occupation`` and ``best_design``
        (:meth:`lowest`), ``floor_occupation``, ``weak_measurement_floor_occupation``,
        ``weak_measurement_parameter``, ``gas_heating_rate_quanta_per_s`` [1/s] and ``status``.
        """
        best, best_name = self.lowest()
        dims = ("pressure_Pa", "efficiency")
        return {
            "occupation": _var((*dims, "design", "mode"), self.occupation,
                               long_name="predicted <b^dagger b> per normal mode and design"),
            "min_occupation": _var((*dims, "mode"), best,
                                   long_name="lowest predicted occupation over the designs"),
            "best_design": _var((*dims, "mode"), best_name.astype(str)),
            "floor_occupation": _var((*dims, "mode"), self.floor, long_name=(
                "conditional-state (Kalman-Bucy) occupation: no feedback goes below it")),
            "weak_measurement_floor_occupation": _var((*dims, "mode"), self.weak_floor, long_name=(
                "(1/sqrt(eta_eff) - 1)/2, eta_eff = Gamma_meas/Gamma_tot")),
            "weak_measurement_parameter": _var((*dims, "mode"), self.weak_parameter, long_name=(
                "sqrt(Gamma_meas Gamma_tot)/nu: << 1 for the weak-measurement formula")),
            "gas_heating_rate_quanta_per_s": _var(("pressure_Pa", "mode"), self.gas_heating, "1/s"),
            "status": _var(dims, self.status)}

    def coordinates(self) -> dict[str, tuple]:
        """The coordinates of :meth:`variables`: pressures [Pa], efficiencies, designs, modes."""
        return {"pressure_Pa": _var("pressure_Pa", self.pressures_Pa, "Pa"),
                "efficiency": _var("efficiency", self.efficiencies,
                                   long_name="total detection efficiency eta"),
                "design": _var("design", list(self.names)), "mode": _var("mode", list(MODE_NAMES))}


@dataclass(frozen=True)
class Region:
    """Where an occupation is below the target on the grid, per mode (:func:`region_below`).

    Attributes
    ----------
    max_pressure_Pa : float
        Highest pressure with a point below the target [Pa].
    efficiency_at_max_pressure : float
        Lowest efficiency below the target at that pressure.
    min_efficiency : float
        Lowest efficiency with a point below the target.
    pressure_at_min_efficiency_Pa : float
        Highest pressure below the target at that efficiency [Pa].
    grid_fraction : float
        Fraction of the grid points below the target.
    """

    max_pressure_Pa: float
    efficiency_at_max_pressure: float
    min_efficiency: float
    pressure_at_min_efficiency_Pa: float
    grid_fraction: float


def region_below(values, pressures_Pa, efficiencies, *, target: float) -> Region | None:
    """The region where ``values`` (n_pressure, n_efficiency) is below ``target``.

    Parameters
    ----------
    values : array_like (n_pressure, n_efficiency)
        An occupation over the grid (NaN counts as not below).
    pressures_Pa, efficiencies : array_like
        The grid's axes [Pa], [1].
    target : float
        The occupation to be below, e.g. 1 (the ground state).

    Returns
    -------
    Region or None
        None where no point is below.
    """
    p, eta = np.asarray(pressures_Pa, float), np.asarray(efficiencies, float)
    below = np.asarray(values, float) < target
    if not below.any():
        return None
    ip = int(np.max(np.nonzero(below.any(axis=1))[0]))
    ie = int(np.min(np.nonzero(below.any(axis=0))[0]))
    return Region(max_pressure_Pa=float(p[ip]),
                  efficiency_at_max_pressure=float(eta[np.nonzero(below[ip])[0]].min()),
                  min_efficiency=float(eta[ie]),
                  pressure_at_min_efficiency_Pa=float(p[np.nonzero(below[:, ie])[0]].max()),
                  grid_fraction=float(below.mean()))


def lowest_point(values) -> tuple[int, int] | None:
    """Indices (pressure, efficiency) of the lowest finite value of a grid (None if none is finite).

    Parameters
    ----------
    values : array_like (n_pressure, n_efficiency)
    """
    values = np.asarray(values, float)
    if not np.isfinite(values).any():
        return None
    i, k = np.unravel_index(np.nanargmin(values), values.shape)
    return int(i), int(k)
