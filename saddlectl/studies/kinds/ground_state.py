"""Study kind ``ground_state``: where feedback can bring each normal mode below one quantum.

Over a grid of gas pressure x total detection efficiency eta, at the setup's power and a fixed
rotation rate, each grid point tries sampled LQG designs for a few state and input weights and
keeps the lowest predicted occupation per mode, beside the conditional-state floor no feedback
goes below (:mod:`saddlectl.control.occupation_designs`; the minima of the three modes may come
from different designs, ``best_design`` says which). Also reported: the photon-recoil heating, the
recoil-limited occupation, the pressure where gas heating equals recoil heating and the
comparison with Gaussian tweezers (:func:`saddlectl.quantum.crossover.recoil_limits`), and a Monte
Carlo check of the chosen design on the nonlinear plant at a few grid points
(:func:`saddlectl.verification.designs.check_occupation_point`).

Detection: ``efficiency_axes: equal`` sets ``detection.efficiency.{x,y,z}`` to eta;
``scaled`` keeps the setup's ratios, eta_i = eta * eta_i,setup / max(eta_setup).
"""

from __future__ import annotations

import dataclasses
import json
import math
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

from saddlectl.config.loading import validate
from saddlectl.config.schema import Fraction, Pressure, Setup
from saddlectl.control.occupation_designs import (
    DESIGN_FAMILIES,
    STATE_WEIGHTS,
    GridColumn,
    OccupationGrid,
    axis_efficiencies,
    column_occupations,
    design_names,
    grid_point_setup,
    lowest_point,
    region_below,
)
from saddlectl.errors import ConfigError, PointStatus
from saddlectl.quantum.crossover import RECOIL_SOURCES, recoil_limits
from saddlectl.quantum.heating import backaction_limited_occupation
from saddlectl.quantum.normal_modes import MODE_NAMES, normal_modes
from saddlectl.studies.executors import TaskFailure
from saddlectl.studies.figures import PA_PER_MBAR, RAD_S_PER_KHZ, Figures, level_line, new_figure
from saddlectl.studies.param_checks import OMEGA_RATIO_MAX, check_before
from saddlectl.studies.registry import StudyKind, register
from saddlectl.studies.summaries import summary_entries
from saddlectl.verification.designs import (
    OccupationChecks,
    OccupationPoint,
    check_occupation_point,
    plan_grid_checks,
)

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
        check_before("warmup_s", self.warmup_s, "duration_s", self.duration_s)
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
    designs: tuple[Literal["periodic", "lti"], ...] = Field(default=DESIGN_FAMILIES, min_length=1)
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
def column_task(column: GridColumn) -> dict:
    """:func:`~saddlectl.control.occupation_designs.column_occupations` as JSON-able lists (a task)."""
    return column_occupations(column).as_record()


def occupation_check_task(point: OccupationPoint) -> dict:
    """:func:`~saddlectl.verification.designs.check_occupation_point` as a record (a task)."""
    return check_occupation_point(point).as_record()


def _or_status(result):
    """A task's result, or the ``failed`` status text of a task that raised."""
    return (PointStatus.FAILED.describe(f"task {result.message}")
            if isinstance(result, TaskFailure) else result)


def compute(model, params: GroundStateParams, ctx) -> xr.Dataset:
    omega = params.omega_ratio * model.omega_c_closed_form()
    fs = params.samples_per_half_turn * omega / math.pi
    modes = normal_modes(model, omega)
    pressures, etas = params.pressures_Pa(), params.efficiencies()
    ref = model.setup.detection.efficiency.as_tuple() if model.setup.detection else (1.0,) * 3
    effs = [axis_efficiencies(e, ref, params.efficiency_axes) for e in etas]
    names = params.design_names()
    setup_json = json.dumps(model.setup.model_dump(mode="json"))
    tasks = {f"column/{i}": GridColumn(setup_json, omega, fs, float(p), tuple(effs), tuple(names))
             for i, p in enumerate(pressures)}
    columns = ctx.map(column_task, tasks, desc="ground-state grid")
    grid = OccupationGrid.from_columns([_or_status(columns[key]) for key in tasks],
                                       pressures_Pa=pressures, efficiencies=etas, names=names)
    data = {**grid.variables(), **recoil_limits(model, modes).variables(),
            "mode_frequency_rad_s": (("mode",), modes.frequencies_rad_s, {"units": "rad/s"}),
            "mode_krein_sign": (("mode",), modes.krein_signs, {"units": "1"}),
            "tweezer_focus_frequency_rad_s": (("axis",), model.gaussian_tweezer_frequencies_rad_s, {
                "units": "rad/s", "long_name": "the same tweezer, curvature at the focus"})}
    coords = {**grid.coordinates(), "source": ("source", list(RECOIL_SOURCES), {"units": "1"}),
              "axis": ("axis", ["x", "y", "z"], {"units": "1"})}
    mc = params.monte_carlo
    if mc.enabled:
        plan = plan_grid_checks(grid, mc.points, setup_json=setup_json, omega_rad_s=omega,
                                sample_rate_hz=fs, axis_efficiencies=effs,
                                seed_sequence=ctx.seed_sequence(), n_particles=mc.n_particles,
                                duration_s=mc.duration_s, warmup_s=mc.warmup_s,
                                substeps=mc.substeps, plant=mc.plant)
        results = ctx.map(occupation_check_task, plan.tasks, desc="Monte Carlo check")
        data.update(plan.variables(OccupationChecks.from_records(
            [_or_status(results[key]) if key in results else None for key in plan.keys])))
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


# ------------------------------------------------------------------------------------ summary
#: the summary of the lowest point of each mode: entry -> variable
_MINIMUM = {"occupation": "min_occupation", "pressure_Pa": "pressure_Pa", "efficiency": "efficiency",
            "design": "best_design", "floor_occupation": "floor_occupation"}
#: the summary of each Monte Carlo point: entry -> variable (the ratio between the two)
_MC_POINT = {"pressure_Pa": "mc_pressure_Pa", "efficiency": "mc_efficiency", "design": "mc_design",
             "status": "mc_status", "predicted": "mc_predicted_occupation",
             "simulated": "mc_simulated_occupation", "sigma": "mc_simulated_sigma"}
_MC_CHECK = {"deviation_sigma": "mc_deviation_sigma", "survived": "mc_survived"}


def _reachable(ds: xr.Dataset, name: str) -> dict:
    """Where ``name`` < 1 on the grid, per mode (:func:`.occupation_designs.region_below`)."""
    p, eta = ds["pressure_Pa"].values, ds["efficiency"].values
    regions = {mode: region_below(ds[name].sel(mode=mode).values, p, eta, target=N_TARGET)
               for mode in MODE_NAMES}
    return {mode: None if r is None else dataclasses.asdict(r) for mode, r in regions.items()}


def summarize(ds: xr.Dataset) -> dict:
    minimum = {}
    for mode in MODE_NAMES:
        at = lowest_point(ds["min_occupation"].sel(mode=mode).values)
        minimum[mode] = None if at is None else summary_entries(
            ds.sel(mode=mode).isel(pressure_Pa=at[0], efficiency=at[1]), _MINIMUM)
    rc = ds["recoil_comparison_quanta_per_s"]
    out = {
        "omega_rad_s": ds.attrs["omega_rad_s"], "omega_ratio": ds.attrs["omega_ratio"],
        "sample_rate_hz": ds.attrs["sample_rate_hz"], "mode_names": list(MODE_NAMES),
        "mode_frequencies_hz": (ds["mode_frequency_rad_s"].values / (2 * math.pi)).tolist(),
        "mode_krein_signs": [int(s) for s in ds["mode_krein_sign"].values],
        "min_occupation_per_mode": minimum,
        "ground_state_reachable": _reachable(ds, "min_occupation"),
        "ground_state_floor_region": _reachable(ds, "floor_occupation"),
        "recoil_heating_quanta_per_s": {s: rc.sel(source=s).values.tolist() for s in RECOIL_SOURCES},
        "tweezer_axis_recoil_heating_quanta_per_s": dict(zip(
            "xyz", ds["tweezer_axis_heating_rate_quanta_per_s"].values.tolist(), strict=True)),
        "recoil_heating_ratio_tweezer_over_saddle": {
            s: (rc.sel(source=s) / rc.sel(source="saddle")).values.tolist() for s in RECOIL_SOURCES[1:]},
        "gas_recoil_crossover_pressure_Pa": ds["gas_recoil_crossover_pressure_Pa"].values.tolist(),
        "recoil_limited_occupation": ds["recoil_limited_occupation"].values.tolist(),
        "backaction_efficiency_for_n1": ds.attrs["backaction_efficiency_for_n1"],
        "status_ok_fraction": float(np.mean(ds["status"].values == PointStatus.OK.value)),
    }
    if "mc_point" in ds.coords:
        dev = ds["mc_deviation_sigma"].values
        points = [ds.isel(mc_point=j) for j in range(ds.sizes["mc_point"])]
        out["monte_carlo"] = [{**summary_entries(at, _MC_POINT), "ratio_simulated_over_predicted": (
            at["mc_simulated_occupation"] / at["mc_predicted_occupation"]).values.tolist(),
            **summary_entries(at, _MC_CHECK)} for at in points]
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
        at = ds.sel(mode=mode).transpose("efficiency", "pressure_Pa", ...)
        grid = at["min_occupation"].values
        mesh = ax.pcolormesh(p_mbar, eta, np.where(grid > 0, grid, np.nan), norm=norm,
                             cmap="viridis", shading="nearest")
        for name, style in (("min_occupation", "-"), ("floor_occupation", "--")):
            level_line(ax, p_mbar, eta, at[name], N_TARGET, colors="w", linestyles=style, linewidths=1.5)
        cross = float(at["gas_recoil_crossover_pressure_Pa"]) / PA_PER_MBAR
        if math.isfinite(cross):
            ax.axvline(cross, color="orange", ls=":", lw=1.5)
        if ds.attrs["efficiency_axes"] == "equal":
            ax.axhline(ds.attrs["backaction_efficiency_for_n1"], color="r", ls="-.", lw=1.0)
        if "mc_point" in ds.coords:
            ax.plot(ds["mc_pressure_Pa"].values / PA_PER_MBAR, ds["mc_efficiency"].values, "o",
                    mfc="none", mec="k", ms=8)
        sign = "+" if int(at["mode_krein_sign"]) > 0 else "-"
        ax.set_title(f"{mode.replace('_', ' ')} ({float(at['mode_frequency_rad_s']) / RAD_S_PER_KHZ:.0f} "
                     f"kHz, Krein {sign})", fontsize=9)
        ax.set(xscale="log", yscale="log", xlabel="pressure [mbar]")
    axes[0, 0].set_ylabel(r"total detection efficiency $\eta$")
    fig.colorbar(mesh, ax=axes[0, -1], label="lowest occupation by feedback")
    fig.suptitle(r"solid: $n = 1$ (best design); dashed: $n = 1$ of the conditional-state floor; "
                 r"dotted: gas = recoil heating; dash-dot: $(1/\sqrt{\eta}-1)/2 = 1$ "
                 r"($\eta = 1/9$); circles: Monte Carlo", fontsize=8)
    return fig


def _plot_cuts(ds: xr.Dataset):
    p_mbar, eta = ds["pressure_Pa"].values / PA_PER_MBAR, ds["efficiency"].values
    fig, axes = new_figure(figsize=(11, 4), nrows=1, ncols=2)
    cuts = ((axes[0], eta, ds.isel(pressure_Pa=0), "conditional floor"),
            (axes[1], p_mbar, ds.isel(efficiency=-1), "floor"))
    for k, mode in enumerate(MODE_NAMES):
        c = f"C{k}"
        for ax, x, at, floor in cuts:
            sel = at.sel(mode=mode)
            ax.plot(x, sel["min_occupation"], "osd"[k], color=c, mfc="none", label=f"{mode}: best design")
            ax.plot(x, sel["floor_occupation"], "-", color=c, label=f"{mode}: {floor}")
            if ax is axes[0]:
                ax.plot(x, sel["weak_measurement_floor_occupation"], ":", color=c)
        axes[1].axhline(float(ds["recoil_limited_occupation"].values[k]), color=c, ls="-.", lw=0.8)
        cross = float(ds["gas_recoil_crossover_pressure_Pa"].values[k]) / PA_PER_MBAR
        if math.isfinite(cross):
            axes[1].axvline(cross, color=c, ls=":", lw=0.8)
    dense = np.geomspace(eta.min(), eta.max(), 200)
    dense = dense[dense < 0.999]
    axes[0].plot(dense, backaction_limited_occupation(dense), "k--", lw=1,
                 label=r"$(1/\sqrt{\eta} - 1)/2$")
    axes[0].set(title=f"at {p_mbar[0]:.2g} mbar (dotted: weak-measurement formula)",
                xlabel=r"total detection efficiency $\eta$")
    axes[1].set(title=rf"at $\eta = {eta[-1]:.3g}$ (dash-dot: recoil-limited; dotted: gas = recoil)",
                xlabel="pressure [mbar]")
    for ax in axes:
        ax.title.set_fontsize(9)
        ax.axhline(N_TARGET, color="0.5", lw=0.6)
        ax.set(xscale="log", yscale="log", ylabel="occupation")
        ax.legend(fontsize=6)
    return fig


def _plot_recoil(ds: xr.Dataset):
    fig, ax = new_figure(figsize=(6, 3.8))
    x = np.arange(len(MODE_NAMES))
    for j, source in enumerate(RECOIL_SOURCES):
        ax.bar(x + 0.27 * (j - 1), ds["recoil_comparison_quanta_per_s"].sel(source=source),
               0.25, label=source.replace("_", " "))
    lab = np.arange(3) + len(MODE_NAMES) + 0.5  # the same-power tweezer along each lab axis
    ax.bar(lab, ds["tweezer_axis_heating_rate_quanta_per_s"], 0.5, color="C3",
           label="tweezer same power, per lab axis")
    ax.set_xticks(np.r_[x, lab], [m.replace("_", " ") for m in MODE_NAMES] + ["tweezer x", "y", "z"])
    ax.set(yscale="log", ylabel="photon-recoil heating [quanta/s]")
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
                grid_point_setup(setup_data, pressure_Pa=getattr(params, p_key), efficiencies=effs)
            except ConfigError as exc:
                raise ConfigError(f"params.{p_key}, params.{e_key}: the grid corner is not a valid "
                                  f"setup ({exc})") from None


register(StudyKind("ground_state", "ground-state feasibility map: lowest occupation per normal mode "
                   "reachable by sampled LQG feedback over pressure x detection efficiency",
                   GroundStateParams, compute, summarize, plot, check=check))
