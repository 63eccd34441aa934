"""Study kind ``ground_state``: where feedback can bring each normal mode below one quantum.

Over a grid of gas pressure x total detection efficiency eta, at the setup's power and a fixed
rotation rate, each grid point tries sampled LQG designs for a few state and input weights
(:mod:`saddlectl.control.occupation_designs`: predicted occupation of each normal mode of the
rotating-frame Hamiltonian, and the conditional-state floor no feedback goes below) and keeps the
lowest per mode (the minima of the three modes may come from different designs; ``best_design``
says which). The study also reports the pressure at which gas heating equals photon-recoil heating
for each mode (:mod:`saddlectl.quantum.crossover`), the recoil-limited occupation (the floor at
eta = 1 without gas), the photon-recoil heating next to Gaussian tweezers of the same power and of
the same mode frequency, and a Monte Carlo check of the chosen design on the nonlinear plant at a
few grid points (:func:`saddlectl.verification.designs.check_design_occupations`).

The floor is a bound, not a target: even the cheapest-control LQG for the occupation cost stays
above it by a margin that grows with Gamma_tot / nu (large for the axial mode of the paper's setup,
whose recoil heating rate exceeds its frequency). The continuous-time LTI design is not a
candidate: with cheap control its closed loop has rates no sampled controller follows; the sampled
LTI design is its exact implementation at the study's sample rate.

Detection: ``efficiency_axes: equal`` sets ``detection.efficiency.{x,y,z}`` to eta;
``scaled`` keeps the setup's ratios, eta_i = eta * eta_i,setup / max(eta_setup).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import xarray as xr
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PositiveFloat,
    ValidationInfo,
    field_validator,
    model_validator,
)
from scipy import constants as sc

from saddlectl.config.loading import apply_overrides, validate
from saddlectl.config.schema import Fraction, Pressure, Setup
from saddlectl.control.occupation_designs import (
    DESIGN_FAMILIES,
    STATE_WEIGHTS,
    axis_efficiencies,
    design_names,
    failure_line,
    lowest_occupations,
    lowest_total_design,
    occupation_design,
    point_occupations,
)
from saddlectl.errors import ConfigError, PointStatus, SaddlectlError
from saddlectl.quantum.crossover import gas_recoil_crossover_pressure_Pa
from saddlectl.quantum.heating import (
    backaction_limited_occupation,
    conditional_occupations,
    mode_heating_rates,
    recoil_comparison,
)
from saddlectl.quantum.normal_modes import MODE_NAMES, normal_modes
from saddlectl.studies.executors import TaskFailure
from saddlectl.studies.figures import PA_PER_MBAR, RAD_S_PER_KHZ, Figures, new_figure
from saddlectl.studies.param_checks import OMEGA_RATIO_MAX
from saddlectl.studies.registry import StudyKind, register
from saddlectl.verification.designs import check_design_occupations

FAMILIES = DESIGN_FAMILIES
SOURCES = ("saddle", "tweezer_same_power", "tweezer_same_frequency")
#: occupation below which a mode counts as "in the ground state"
N_TARGET = 1.0


class MonteCarloParams(BaseModel):
    """Check of the chosen designs on the nonlinear stochastic simulator at a few grid points."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    enabled: bool = True
    points: tuple[tuple[Pressure, Fraction], ...] = Field(
        default=((1e-7, 1.0), (1e-4, 0.3), (1e-2, 0.03)), min_length=1, max_length=20,
        description="(pressure, efficiency) pairs, each snapped to the nearest grid point")
    n_particles: int = Field(default=256, ge=2, le=100000)
    duration_s: float = Field(default=200e-6, gt=0, description="simulated time per point [s]")
    warmup_s: float = Field(default=10e-6, ge=0, description="discarded initial time [s]")
    substeps: int = Field(default=10, ge=1, le=1000, description="integrator steps per sample")
    plant: Literal["full", "linear"] = "full"

    @model_validator(mode="after")
    def _times(self):
        if self.warmup_s >= self.duration_s:
            raise ValueError(f"warmup_s: got {self.warmup_s:g} s, expected a value below "
                             f"duration_s = {self.duration_s:g} s")
        return self


class GroundStateParams(BaseModel):
    """Parameters of a ``ground_state`` study."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    pressure_start: Pressure = Field(default=1e-7, gt=0, description="lowest pressure [Pa]")
    pressure_stop: Pressure = Field(default=0.1, gt=0, description="highest pressure [Pa]")
    n_pressure: int = Field(default=13, ge=1, le=400, description="log-spaced pressures")
    efficiency_start: Fraction = Field(default=1e-3, gt=0, le=1, description="lowest eta")
    efficiency_stop: Fraction = Field(default=1.0, gt=0, le=1, description="highest eta")
    n_efficiency: int = Field(default=10, ge=1, le=400, description="log-spaced efficiencies")
    efficiency_axes: Literal["equal", "scaled"] = "equal"
    omega_ratio: float = Field(default=1.5, gt=1, le=OMEGA_RATIO_MAX,
                               description="Omega / Omega_c (closed form)")
    samples_per_half_turn: int = Field(default=12, ge=2, le=10000,
                                       description="N: sample rate fs = N Omega / pi")
    designs: tuple[Literal["periodic", "lti"], ...] = Field(default=FAMILIES, min_length=1)
    state_weights: tuple[Literal["occupation", "energy"], ...] = Field(default=STATE_WEIGHTS,
                                                                       min_length=1)
    input_weights: tuple[PositiveFloat, ...] = Field(
        default=(1e-3, 0.1, 10.0), min_length=1, description="w of R = w / (m Omega^2) I")
    monte_carlo: MonteCarloParams = Field(default_factory=MonteCarloParams)

    @field_validator("pressure_stop", "efficiency_stop")
    @classmethod
    def _stop_after_start(cls, value, info: ValidationInfo):
        name = info.field_name.split("_")[0]
        start = info.data.get(f"{name}_start")
        if start is not None and value < start:
            raise ValueError(f"got {value:g}, below {name}_start = {start:g}")
        return value

    @field_validator("n_pressure", "n_efficiency")
    @classmethod
    def _single_value(cls, value, info: ValidationInfo):
        name = info.field_name.split("_")[1]
        start, stop = info.data.get(f"{name}_start"), info.data.get(f"{name}_stop")
        if start is not None and start == stop and value != 1:
            raise ValueError(f"{name}_start = {name}_stop = {start:g} needs n_{name} = 1, "
                             f"got {value}")
        return value

    @field_validator("monte_carlo")
    @classmethod
    def _points_on_grid(cls, value, info: ValidationInfo):
        # also when disabled (smoke): the points must stay valid for a run that enables them
        d = info.data
        if any(d.get(k) is None for k in ("pressure_start", "pressure_stop", "efficiency_start",
                                          "efficiency_stop")):
            return value
        for i, (p, eta) in enumerate(value.points):
            if not (d["pressure_start"] * (1 - 1e-9) <= p <= d["pressure_stop"] * (1 + 1e-9)
                    and d["efficiency_start"] * (1 - 1e-9) <= eta
                    <= d["efficiency_stop"] * (1 + 1e-9)):
                raise ValueError(f"points.{i}: ({p:g} Pa, {eta:g}) is outside the grid "
                                 "(pressure_start..pressure_stop, efficiency_start..efficiency_stop)")
        return value

    def pressures_Pa(self) -> np.ndarray:
        """The pressure grid [Pa]."""
        return np.geomspace(self.pressure_start, self.pressure_stop, self.n_pressure)

    def efficiencies(self) -> np.ndarray:
        """The total-efficiency grid."""
        return np.geomspace(self.efficiency_start, self.efficiency_stop, self.n_efficiency)

    def design_names(self) -> list[str]:
        """``family/state_weight/input_weight`` of every design tried at each point."""
        return design_names(self.designs, self.state_weights, self.input_weights)


# ------------------------------------------------------------------------------------ tasks
def _point_setup(base: dict, pressure_Pa: float, efficiencies) -> Setup:
    over = {"gas.pressure": float(pressure_Pa)}
    over.update({f"detection.efficiency.{a}": float(e) for a, e in zip("xyz", efficiencies,
                                                                       strict=True)})
    return validate(Setup, apply_overrides(base, over))


@dataclass(frozen=True)
class GridColumn:
    """Task payload of ``ground_state``: one pressure, every efficiency of the grid."""

    base_setup_json: str
    omega_rad_s: float
    sample_rate_hz: float
    pressure_Pa: float
    efficiencies: tuple[tuple[float, float, float], ...]
    designs: tuple[str, ...]


def evaluate_column(column: GridColumn) -> dict:
    """:func:`~saddlectl.control.occupation_designs.point_occupations` at every efficiency of one
    pressure, as JSON-able lists (a task; a point that fails gets NaN and its status)."""
    from saddlectl.model import TrapModel

    nan3 = [math.nan] * 3
    base = json.loads(column.base_setup_json)
    out = {"occupation": [], "floor": [], "weak_floor": [], "weak_parameter": [], "status": [],
           "gas_heating": nan3}
    for k, eff in enumerate(column.efficiencies):
        try:
            point = point_occupations(TrapModel(_point_setup(base, column.pressure_Pa, eff)),
                                      column.omega_rad_s, column.sample_rate_hz, column.designs)
        except (SaddlectlError, ArithmeticError, np.linalg.LinAlgError) as exc:
            out["occupation"].append([nan3] * len(column.designs))
            for key in ("floor", "weak_floor", "weak_parameter"):
                out[key].append(nan3)
            out["status"].append(PointStatus.FAILED.describe(failure_line(exc)))
            continue
        if k == 0:
            out["gas_heating"] = point.gas_heating.tolist()
        out["occupation"].append(point.occupation.tolist())
        out["floor"].append(point.floor.tolist())
        out["weak_floor"].append(point.weak_floor.tolist())
        out["weak_parameter"].append(point.weak_parameter.tolist())
        out["status"].append(point.status)
    return out


@dataclass(frozen=True)
class MonteCarloPoint:
    """Task payload of ``ground_state``: the chosen design at one grid point on the plant."""

    base_setup_json: str
    omega_rad_s: float
    sample_rate_hz: float
    pressure_Pa: float
    efficiency: tuple[float, float, float]
    design: str
    seed: int
    check: MonteCarloParams


def monte_carlo_point(point: MonteCarloPoint) -> dict:
    """:func:`~saddlectl.verification.designs.check_design_occupations` of one point (a task)."""
    from saddlectl.model import TrapModel

    model = TrapModel(_point_setup(json.loads(point.base_setup_json), point.pressure_Pa,
                                   point.efficiency))
    modes = normal_modes(model, point.omega_rad_s)
    design = occupation_design(model, modes, point.omega_rad_s, point.sample_rate_hz, point.design)
    mc = point.check
    return check_design_occupations(model, design, n_particles=mc.n_particles,
                                    duration_s=mc.duration_s, warmup_s=mc.warmup_s,
                                    substeps=mc.substeps, seed=point.seed, plant=mc.plant,
                                    modes=modes).as_record()


def compute(model, params: GroundStateParams, ctx) -> xr.Dataset:
    omega = params.omega_ratio * model.omega_c_closed_form()
    fs = params.samples_per_half_turn * omega / math.pi
    modes = normal_modes(model, omega)
    pressures, etas = params.pressures_Pa(), params.efficiencies()
    ref = model.setup.detection.efficiency.as_tuple() if model.setup.detection else (1.0,) * 3
    effs = [axis_efficiencies(e, ref, params.efficiency_axes) for e in etas]
    names = params.design_names()
    common = (json.dumps(model.setup.model_dump(mode="json")), omega, fs)
    tasks = {f"column/{i}": GridColumn(*common, float(p), tuple(effs), tuple(names))
             for i, p in enumerate(pressures)}
    columns = ctx.map(evaluate_column, tasks, desc="ground-state grid")
    shape = (len(pressures), len(etas))
    occ = np.full((*shape, len(names), 3), np.nan)
    floor, weak, weak_par = (np.full((*shape, 3), np.nan) for _ in range(3))
    gas_heat = np.full((len(pressures), 3), np.nan)
    status = np.full(shape, "", dtype=object)
    for i, key in enumerate(tasks):
        col = columns[key]
        if isinstance(col, TaskFailure):
            status[i, :] = PointStatus.FAILED.describe(f"task {col.message}")
            continue
        occ[i], floor[i], weak[i] = col["occupation"], col["floor"], col["weak_floor"]
        weak_par[i], gas_heat[i], status[i, :] = col["weak_parameter"], col["gas_heating"], col["status"]
    best, best_name = lowest_occupations(occ, names)

    recoil = model.recoil_force_psd_two_sided
    recoil_rates = mode_heating_rates(modes, recoil)
    tweezer = model.tweezer()
    a_tw, _ = tweezer.rotating_frame_matrices(0.0)
    tw_freq = np.sqrt(-np.diag(a_tw[3:, :3]))
    comparison = recoil_comparison(modes, saddle_recoil_psd_N2_s=recoil,
                                   tweezer_frequencies_rad_s=tw_freq,
                                   tweezer_recoil_psd_N2_s=tweezer.recoil_force_psd_two_sided)
    ideal_imp = sc.hbar**2 / (4.0 * recoil)  # eta = 1 on every axis
    recoil_floor = conditional_occupations(modes, force_psd_N2_s=recoil,
                                           imprecision_psd_m2_s=ideal_imp)
    crossover = gas_recoil_crossover_pressure_Pa(model, modes, recoil_rates)

    dims, mode = ("pressure_Pa", "efficiency"), ("mode",)
    data = {
        "occupation": ((*dims, "design", "mode"), occ, {
            "units": "1", "long_name": "predicted <b^dagger b> per normal mode and design"}),
        "min_occupation": ((*dims, "mode"), best, {
            "units": "1", "long_name": "lowest predicted occupation over the designs"}),
        "best_design": ((*dims, "mode"), best_name.astype(str), {"units": "1"}),
        "floor_occupation": ((*dims, "mode"), floor, {
            "units": "1", "long_name": "conditional-state (Kalman-Bucy) occupation: no feedback "
                                       "goes below it"}),
        "weak_measurement_floor_occupation": ((*dims, "mode"), weak, {
            "units": "1", "long_name": "(1/sqrt(eta_eff) - 1)/2, eta_eff = Gamma_meas/Gamma_tot"}),
        "weak_measurement_parameter": ((*dims, "mode"), weak_par, {
            "units": "1", "long_name": "sqrt(Gamma_meas Gamma_tot)/nu: << 1 for the weak-"
                                       "measurement formula"}),
        "gas_heating_rate_quanta_per_s": (("pressure_Pa", "mode"), gas_heat, {"units": "1/s"}),
        "recoil_heating_rate_quanta_per_s": (mode, recoil_rates, {"units": "1/s"}),
        "gas_recoil_crossover_pressure_Pa": (mode, crossover, {
            "units": "Pa", "long_name": "gas heating = photon-recoil heating"}),
        "recoil_limited_occupation": (mode, recoil_floor.occupations, {
            "units": "1", "long_name": "conditional occupation at eta = 1 without gas"}),
        "mode_frequency_rad_s": (mode, modes.frequencies_rad_s, {"units": "rad/s"}),
        "mode_krein_sign": (mode, modes.krein_signs, {"units": "1"}),
        "recoil_comparison_quanta_per_s": (("source", "mode"), np.array([
            comparison.saddle_quanta_per_s, comparison.tweezer_same_power_quanta_per_s,
            comparison.tweezer_same_frequency_quanta_per_s]), {
            "units": "1/s", "long_name": "photon-recoil heating rate"}),
        "same_frequency_power_factor": (mode, comparison.same_frequency_power_factors, {
            "units": "1", "long_name": "power of the same-frequency tweezer / setup power"}),
        "tweezer_frequency_rad_s": (("axis",), comparison.tweezer_frequencies_rad_s, {
            "units": "rad/s", "long_name": "Gaussian tweezer of the same power, at its equilibrium"}),
        "tweezer_focus_frequency_rad_s": (("axis",), model.gaussian_tweezer_frequencies_rad_s, {
            "units": "rad/s", "long_name": "the same tweezer, curvature at the focus"}),
        "tweezer_axis_heating_rate_quanta_per_s": (("axis",), comparison.tweezer_axis_quanta_per_s,
                                                   {"units": "1/s"}),
        "status": (dims, status.astype(str), {"units": "1"}),
    }
    coords = {"pressure_Pa": ("pressure_Pa", pressures, {"units": "Pa"}),
              "efficiency": ("efficiency", etas, {"units": "1", "long_name": "total detection "
                                                  "efficiency eta"}),
              "design": ("design", names, {"units": "1"}),
              "mode": ("mode", list(MODE_NAMES), {"units": "1"}),
              "source": ("source", list(SOURCES), {"units": "1"}),
              "axis": ("axis", ["x", "y", "z"], {"units": "1"})}
    mc = params.monte_carlo
    if mc.enabled:
        data.update(_monte_carlo(params, mc, common, pressures, etas, effs, occ, names, ctx))
        coords["mc_point"] = ("mc_point", np.arange(len(mc.points)), {"units": "1"})
    attrs = {"omega_rad_s": omega, "omega_ratio": params.omega_ratio, "sample_rate_hz": fs,
             "samples_per_half_turn": params.samples_per_half_turn,
             "efficiency_axes": params.efficiency_axes, "setup_efficiencies": list(ref),
             "setup_name": model.setup.name, "setup_power_W": model.beam.power_W,
             "backaction_efficiency_for_n1": float(1.0 / (2 * N_TARGET + 1) ** 2),
             "floor_formulas": (
                 "floor_occupation: n_k(P), P the stationary Kalman-Bucy error covariance with "
                 "turn-averaged force diffusion and information; weak_measurement_floor: "
                 "(1/sqrt(eta_eff)-1)/2; backaction line: (1/sqrt(eta)-1)/2 = 1 at eta = 1/9; "
                 "crossover: Gamma_gas,k(p) = Gamma_rec,k, Gamma = (D_zeta[X,X]+D_zeta[P,P])/(2 hbar)")}
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _nearest(grid: np.ndarray, value: float) -> int:
    return int(np.argmin(np.abs(np.log(grid) - math.log(value))))


def _monte_carlo(params, mc, common, pressures, etas, effs, occ, names, ctx) -> dict:
    children = ctx.seed_sequence().spawn(len(mc.points))
    tasks, chosen = {}, []
    for j, (p, eta) in enumerate(mc.points):
        i, k = _nearest(pressures, p), _nearest(etas, eta)
        design = lowest_total_design(occ[i, k], names)
        chosen.append((i, k, design))
        if design:
            tasks[f"mc/{j}"] = MonteCarloPoint(*common, float(pressures[i]), effs[k], design,
                                               int(children[j].generate_state(1)[0]), mc)
    results = ctx.map(monte_carlo_point, tasks, desc="Monte Carlo check")
    n = len(mc.points)
    pred, sim, sig = (np.full((n, 3), np.nan) for _ in range(3))
    surv = np.full(n, np.nan)
    status = []
    for j in range(n):
        r = results.get(f"mc/{j}")
        if r is None:
            status.append(PointStatus.NO_DESIGN.describe())
        elif isinstance(r, TaskFailure):
            status.append(PointStatus.FAILED.describe(f"task {r.message}"))
        else:
            pred[j], sim[j], sig[j], surv[j] = r["predicted"], r["simulated"], r["sigma"], r["survived"]
            status.append(PointStatus.OK.describe())
    pt = ("mc_point",)
    with np.errstate(invalid="ignore", divide="ignore"):
        deviation = (sim - pred) / sig
    return {
        "mc_pressure_Pa": (pt, np.array([pressures[c[0]] for c in chosen]), {"units": "Pa"}),
        "mc_efficiency": (pt, np.array([etas[c[1]] for c in chosen]), {"units": "1"}),
        "mc_design": (pt, np.array([c[2] for c in chosen], dtype=str), {"units": "1"}),
        "mc_predicted_occupation": ((*pt, "mode"), pred, {"units": "1"}),
        "mc_simulated_occupation": ((*pt, "mode"), sim, {
            "units": "1", "long_name": f"{mc.n_particles} particles, {mc.duration_s:g} s, "
                                       f"{mc.plant} plant"}),
        "mc_simulated_sigma": ((*pt, "mode"), sig, {
            "units": "1", "long_name": "particle-to-particle std / sqrt(n)"}),
        "mc_deviation_sigma": ((*pt, "mode"), deviation, {
            "units": "1", "long_name": "(simulated - predicted) / sigma"}),
        "mc_survived": (pt, surv, {"units": "1"}),
        "mc_status": (pt, np.array(status, dtype=str), {"units": "1"}),
    }


# ------------------------------------------------------------------------------------ summary
def _reachable(ds: xr.Dataset, name: str) -> dict:
    """Where ``name`` < 1 on the grid, per mode."""
    out = {}
    p, eta = ds["pressure_Pa"].values, ds["efficiency"].values
    for mode in MODE_NAMES:
        below = ds[name].sel(mode=mode).values < N_TARGET  # (pressure, efficiency)
        if not below.any():
            out[mode] = None
            continue
        ip = int(np.max(np.nonzero(below.any(axis=1))[0]))
        ie = int(np.min(np.nonzero(below.any(axis=0))[0]))
        out[mode] = {"max_pressure_Pa": float(p[ip]),
                     "efficiency_at_max_pressure": float(eta[np.nonzero(below[ip])[0]].min()),
                     "min_efficiency": float(eta[ie]),
                     "pressure_at_min_efficiency_Pa": float(p[np.nonzero(below[:, ie])[0]].max()),
                     "grid_fraction": float(below.mean())}
    return out


def summarize(ds: xr.Dataset) -> dict:
    minimum = {}
    for mode in MODE_NAMES:
        grid = ds["min_occupation"].sel(mode=mode)
        values = grid.values
        if not np.isfinite(values).any():
            minimum[mode] = None
            continue
        i, k = np.unravel_index(np.nanargmin(values), values.shape)
        minimum[mode] = {"occupation": float(values[i, k]),
                         "pressure_Pa": float(ds["pressure_Pa"].values[i]),
                         "efficiency": float(ds["efficiency"].values[k]),
                         "design": str(ds["best_design"].sel(mode=mode).values[i, k]),
                         "floor_occupation": float(ds["floor_occupation"].sel(mode=mode).values[i, k])}
    rc = ds["recoil_comparison_quanta_per_s"]
    out = {
        "omega_rad_s": ds.attrs["omega_rad_s"], "omega_ratio": ds.attrs["omega_ratio"],
        "sample_rate_hz": ds.attrs["sample_rate_hz"], "mode_names": list(MODE_NAMES),
        "mode_frequencies_hz": (ds["mode_frequency_rad_s"].values / (2 * math.pi)).tolist(),
        "mode_krein_signs": [int(s) for s in ds["mode_krein_sign"].values],
        "min_occupation_per_mode": minimum,
        "ground_state_reachable": _reachable(ds, "min_occupation"),
        "ground_state_floor_region": _reachable(ds, "floor_occupation"),
        "recoil_heating_quanta_per_s": {s: rc.sel(source=s).values.tolist() for s in SOURCES},
        "tweezer_axis_recoil_heating_quanta_per_s": dict(zip(
            "xyz", ds["tweezer_axis_heating_rate_quanta_per_s"].values.tolist(), strict=True)),
        "recoil_heating_ratio_tweezer_over_saddle": {
            s: (rc.sel(source=s) / rc.sel(source="saddle")).values.tolist() for s in SOURCES[1:]},
        "gas_recoil_crossover_pressure_Pa": ds["gas_recoil_crossover_pressure_Pa"].values.tolist(),
        "recoil_limited_occupation": ds["recoil_limited_occupation"].values.tolist(),
        "backaction_efficiency_for_n1": ds.attrs["backaction_efficiency_for_n1"],
        "status_ok_fraction": float(np.mean(ds["status"].values == PointStatus.OK.value)),
    }
    if "mc_point" in ds.coords:
        dev = ds["mc_deviation_sigma"].values
        out["monte_carlo"] = [{
            "pressure_Pa": float(ds["mc_pressure_Pa"].values[j]),
            "efficiency": float(ds["mc_efficiency"].values[j]),
            "design": str(ds["mc_design"].values[j]), "status": str(ds["mc_status"].values[j]),
            "predicted": ds["mc_predicted_occupation"].values[j].tolist(),
            "simulated": ds["mc_simulated_occupation"].values[j].tolist(),
            "sigma": ds["mc_simulated_sigma"].values[j].tolist(),
            "ratio_simulated_over_predicted": (ds["mc_simulated_occupation"].values[j]
                                               / ds["mc_predicted_occupation"].values[j]).tolist(),
            "deviation_sigma": dev[j].tolist(), "survived": float(ds["mc_survived"].values[j])}
            for j in range(ds.sizes["mc_point"])]
        out["mc_max_abs_deviation_sigma"] = (float(np.nanmax(np.abs(dev)))
                                             if np.isfinite(dev).any() else None)
    return out


# ------------------------------------------------------------------------------------ figures
def plot(ds: xr.Dataset) -> Figures:
    return {"ground_state_map": _plot_maps(ds), "ground_state_cuts": _plot_cuts(ds),
            "recoil_heating": _plot_recoil(ds)}


def _plot_maps(ds: xr.Dataset):
    from matplotlib import colors

    p_mbar, eta = ds["pressure_Pa"].values / PA_PER_MBAR, ds["efficiency"].values
    fig, axes = new_figure(figsize=(13, 4.2), nrows=1, ncols=3, squeeze=False)
    values = ds["min_occupation"].values
    finite = values[np.isfinite(values) & (values > 0)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (1e-2, 1e2)
    norm = colors.LogNorm(vmin=min(lo, 0.5), vmax=max(hi, 2.0))
    for ax, mode in zip(axes[0], MODE_NAMES, strict=True):
        grid = ds["min_occupation"].sel(mode=mode).transpose("efficiency", "pressure_Pa").values
        mesh = ax.pcolormesh(p_mbar, eta, np.where(grid > 0, grid, np.nan), norm=norm,
                             cmap="viridis", shading="nearest")
        if p_mbar.size > 1 and eta.size > 1:
            for name, style in (("min_occupation", "-"), ("floor_occupation", "--")):
                g = ds[name].sel(mode=mode).transpose("efficiency", "pressure_Pa").values
                if np.nanmin(g) < N_TARGET < np.nanmax(g):
                    ax.contour(p_mbar, eta, g, levels=[N_TARGET], colors="w", linestyles=style,
                               linewidths=1.5)
        cross = float(ds["gas_recoil_crossover_pressure_Pa"].sel(mode=mode)) / PA_PER_MBAR
        if math.isfinite(cross):
            ax.axvline(cross, color="orange", ls=":", lw=1.5)
        if ds.attrs["efficiency_axes"] == "equal":
            ax.axhline(ds.attrs["backaction_efficiency_for_n1"], color="r", ls="-.", lw=1.0)
        if "mc_point" in ds.coords:
            ax.plot(ds["mc_pressure_Pa"].values / PA_PER_MBAR, ds["mc_efficiency"].values, "o",
                    mfc="none", mec="k", ms=8)
        k = list(MODE_NAMES).index(mode)
        sign = "+" if int(ds["mode_krein_sign"].values[k]) > 0 else "-"
        ax.set_title(f"{mode.replace('_', ' ')} "
                     f"({ds['mode_frequency_rad_s'].values[k] / RAD_S_PER_KHZ:.0f} kHz, "
                     f"Krein {sign})", fontsize=9)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("pressure [mbar]")
    axes[0, 0].set_ylabel(r"total detection efficiency $\eta$")
    fig.colorbar(mesh, ax=axes[0, -1], label="lowest occupation by feedback")
    fig.suptitle(r"solid: $n = 1$ (best design); dashed: $n = 1$ of the conditional-state floor; "
                 r"dotted: gas = recoil heating; dash-dot: $(1/\sqrt{\eta}-1)/2 = 1$ "
                 r"($\eta = 1/9$); circles: Monte Carlo", fontsize=8)
    return fig


def _plot_cuts(ds: xr.Dataset):
    p_mbar, eta = ds["pressure_Pa"].values / PA_PER_MBAR, ds["efficiency"].values
    fig, axes = new_figure(figsize=(11, 4), nrows=1, ncols=2)
    low_p = {"pressure_Pa": 0}
    for k, mode in enumerate(MODE_NAMES):
        c, marker = f"C{k}", "osd"[k]
        sel = ds.isel(low_p).sel(mode=mode)
        axes[0].plot(eta, sel["min_occupation"], marker, color=c, mfc="none",
                     label=f"{mode}: best design")
        axes[0].plot(eta, sel["floor_occupation"], "-", color=c, label=f"{mode}: conditional floor")
        axes[0].plot(eta, sel["weak_measurement_floor_occupation"], ":", color=c)
        sel = ds.isel(efficiency=-1).sel(mode=mode)
        axes[1].plot(p_mbar, sel["min_occupation"], marker, color=c, mfc="none",
                     label=f"{mode}: best design")
        axes[1].plot(p_mbar, sel["floor_occupation"], "-", color=c, label=f"{mode}: floor")
        axes[1].axhline(float(ds["recoil_limited_occupation"].values[k]), color=c, ls="-.", lw=0.8)
        cross = float(ds["gas_recoil_crossover_pressure_Pa"].values[k]) / PA_PER_MBAR
        if math.isfinite(cross):
            axes[1].axvline(cross, color=c, ls=":", lw=0.8)
    dense = np.geomspace(eta.min(), eta.max(), 200)
    dense = dense[dense < 0.999]
    axes[0].plot(dense, backaction_limited_occupation(dense), "k--", lw=1,
                 label=r"$(1/\sqrt{\eta} - 1)/2$")
    axes[0].set_title(f"at {p_mbar[0]:.2g} mbar (dotted: weak-measurement formula)", fontsize=9)
    axes[0].set_xlabel(r"total detection efficiency $\eta$")
    axes[1].set_title(rf"at $\eta = {eta[-1]:.3g}$ (dash-dot: recoil-limited; dotted: gas = recoil)",
                      fontsize=9)
    axes[1].set_xlabel("pressure [mbar]")
    for ax in axes:
        ax.axhline(N_TARGET, color="0.5", lw=0.6)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylabel("occupation")
        ax.legend(fontsize=6)
    return fig


def _plot_recoil(ds: xr.Dataset):
    fig, ax = new_figure(figsize=(6, 3.8))
    x = np.arange(len(MODE_NAMES))
    for j, source in enumerate(SOURCES):
        ax.bar(x + 0.27 * (j - 1), ds["recoil_comparison_quanta_per_s"].sel(source=source),
               0.25, label=source.replace("_", " "))
    lab = np.arange(3) + len(MODE_NAMES) + 0.5  # the same-power tweezer along each lab axis
    ax.bar(lab, ds["tweezer_axis_heating_rate_quanta_per_s"], 0.5, color="C3",
           label="tweezer same power, per lab axis")
    ax.set_xticks(np.r_[x, lab], [m.replace("_", " ") for m in MODE_NAMES] + ["tweezer x", "y", "z"])
    ax.set_yscale("log")
    ax.set_ylabel("photon-recoil heating [quanta/s]")
    ax.set_title(f"{ds.attrs['setup_name']}, {ds.attrs['setup_power_W']:g} W", fontsize=9)
    ax.legend(fontsize=7)
    return fig


# ------------------------------------------------------------------------------------ checks
def check(params: GroundStateParams, setup_data: dict) -> None:
    """The corner setups of the grid must be valid, and ``scaled`` needs a detection section."""
    detection = setup_data.get("detection")
    if params.efficiency_axes == "scaled" and not detection:
        raise ConfigError("params.efficiency_axes: 'scaled' keeps the setup's efficiency ratios, "
                          "but the setup has no detection section; use 'equal'")
    ref = (1.0, 1.0, 1.0)
    if detection:
        ref = tuple(validate(Setup, setup_data).detection.efficiency.as_tuple())
    for p_key in ("pressure_start", "pressure_stop"):
        for e_key in ("efficiency_start", "efficiency_stop"):
            effs = axis_efficiencies(getattr(params, e_key), ref, params.efficiency_axes)
            try:
                _point_setup(setup_data, getattr(params, p_key), effs)
            except ConfigError as exc:
                raise ConfigError(f"params.{p_key}, params.{e_key}: the grid corner is not a valid "
                                  f"setup ({exc})") from None


register(StudyKind("ground_state", "ground-state feasibility map: lowest occupation per normal mode "
                   "reachable by sampled LQG feedback over pressure x detection efficiency",
                   GroundStateParams, compute, summarize, plot, check=check))
