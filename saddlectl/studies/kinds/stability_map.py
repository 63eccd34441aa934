"""Study kind ``stability_map``: Floquet stability of the lab-frame saddle over a grid of two parameters.

Each axis is ``omega_ratio`` (mean rotation in units of the closed-form Omega_c of the study's
setup), ``omega`` (rad/s) or any numeric setup value by its dotted key (``gas.pressure``,
``beam.ellipticity``, ``modulation.rotation_frequency``...), on a linear or log grid::

    params:
      x: {param: gas.pressure, start: 1e-6 mbar, stop: 100 mbar, num: 41, scale: log}
      y: {param: omega_ratio, start: 0.5, stop: 1.5, num: 81}
      omega_ratio: 1.5          # mean rotation when neither axis is a rotation rate
      monte_carlo: {enabled: true, n_x: 4, n_y: 5, n_particles: 16, duration_s: 1e-3}

The dataset has ``max_abs_multiplier``, ``growth_rate_per_s``, ``stable``, ``period_s``,
``omega_rad_s``, ``frame`` and ``status`` on dims named after the parameters (dots become
underscores: ``gas_pressure``, ``omega_ratio``), the ideal-trap boundaries along the other axis
when one axis is a rotation rate (``omega_c_closed_form_rad_s``: closed form at the focus;
``omega_c_linearised_rad_s``: rotating-frame eigenvalues of the full linearization at z_eq), and the
Monte Carlo ``mc_survival_fraction`` (within 3 w0) and ``mc_center_fraction`` (within
``center_radius_waists`` of the equilibrium) on the sub-grid dims ``<dim>_mc``. Grid columns (one value of
``x``) are the tasks of the executor and of the checkpoint, so put the parameter that changes the
physics (pressure, radius) on ``x``.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field, model_validator

from saddlectl.errors import PointStatus
from saddlectl.studies import map_tasks as maps
from saddlectl.studies.executors import SerialExecutor
from saddlectl.studies.figures import OMEGA_RATIO, PA_PER_MBAR, RAD_S_PER_KHZ, Figures, level_line, new_figure
from saddlectl.studies.param_checks import OmegaRatioOrZero, Plant, check_steps
from saddlectl.studies.registry import StudyKind, register
from saddlectl.studies.task_fields import FieldSpec, gather_variables


class AxisParams(BaseModel):
    """One swept parameter: ``param`` and either ``values`` or ``start``/``stop``/``num``/``scale``."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    param: str = Field(description="omega_ratio, omega [rad/s] or a dotted numeric setup key")
    start: float | str | None = Field(default=None, description="first value (SI or with units)")
    stop: float | str | None = Field(default=None, description="last value (SI or with units)")
    num: int = Field(default=21, ge=1, le=4000, description="number of grid values")
    scale: Literal["linear", "log"] = "linear"
    values: tuple[float | str, ...] | None = Field(default=None, min_length=1,
                                                   description="explicit grid (instead of start/stop)")

    @model_validator(mode="after")
    def _check(self):
        self.axis()  # raises ValueError with a clear message
        return self

    def axis(self) -> maps.MapAxis:
        """The grid in SI units (:func:`~saddlectl.studies.map_tasks.map_axis`)."""
        return maps.map_axis(self.param, start=self.start, stop=self.stop, num=self.num, scale=self.scale,
                             values=self.values)


class MonteCarloParams(BaseModel):
    """Optional check of the map with the nonlinear stochastic simulator on a coarse sub-grid."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    enabled: bool = False
    n_x: int = Field(default=4, ge=1, le=100, description="sub-grid points along x")
    n_y: int = Field(default=4, ge=1, le=100, description="sub-grid points along y")
    n_particles: int = Field(default=16, ge=1, le=100000, description="particles per point")
    duration_s: float = Field(default=1e-3, gt=0, description="survival time [s]")
    dt_s: float = Field(default=10e-9, gt=0, description="integrator step [s]")
    plant: Plant = "full"
    center_radius_waists: float = Field(
        default=0.1, gt=0, description="'at the centre': final distance from the equilibrium below "
                                       "this many waists")

    @model_validator(mode="after")
    def _steps(self):
        check_steps("duration_s", self.duration_s, "dt_s", self.dt_s)
        return self


class MapParams(BaseModel):
    """Parameters of a ``stability_map`` study."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    x: AxisParams
    y: AxisParams
    omega_ratio: OmegaRatioOrZero = Field(
        default=1.5, description="Omega / Omega_c when no axis is a rotation rate")
    frame: Literal["auto", "lab", "rotating"] = "auto"
    max_multiple: int = Field(default=64, ge=1, le=10000,
                              description="largest common period in units of the longest one")
    n_intervals: int | None = Field(default=None, ge=1, le=1000000,
                                    description="Magnus steps per period (default: automatic)")
    monte_carlo: MonteCarloParams = Field(default_factory=MonteCarloParams)

    @model_validator(mode="after")
    def _distinct(self):
        if self.x.param == self.y.param:
            raise ValueError(f"x and y sweep the same parameter {self.x.param!r}")
        if self.x.param in maps.STUDY_PARAMETERS and self.y.param in maps.STUDY_PARAMETERS:
            raise ValueError("at most one axis can be a rotation rate (omega_ratio or omega)")
        return self


def compute(model, params: MapParams, ctx) -> xr.Dataset:
    x, y = params.x.axis(), params.y.axis()
    omega_c = model.omega_c_closed_form()
    base = model.setup.model_dump_json()
    grid = maps.MapGrid(base, x.param, y.param, omega_c, params.omega_ratio * omega_c,
                        frame=params.frame, max_multiple=params.max_multiple,
                        n_intervals=params.n_intervals)
    tasks = {f"map/{i}": maps.MapColumn(grid, xv, y.values) for i, xv in enumerate(x.values)}
    columns = ctx.map(maps.evaluate_column, tasks, desc="stability map")
    specs = {name: spec._replace(dims=(y.dim,)) for name, spec in maps.COLUMN_FIELDS.items()}
    data = gather_variables(columns, list(tasks), specs, dims=(x.dim,),
                            sizes={x.dim: len(x.values), y.dim: len(y.values)})
    coords = {axis.dim: (axis.dim, np.asarray(axis.values), {"units": axis.units, "parameter": axis.param,
                                                            "scale": axis.scale}) for axis in (x, y)}
    if x.is_omega or y.is_omega:  # the ideal-trap boundary along the other axis
        other = y if x.is_omega else x
        ref_tasks = {f"ref/{k}": maps.ReferencePoint(base, () if other.is_omega else ((other.param, v),))
                     for k, v in enumerate(other.values)}
        # in this process: one TrapModel per value, and the sympy closed form is already derived
        # here (a fresh worker would spend seconds deriving it again)
        refs = ctx.map(maps.reference_point, ref_tasks, desc="reference boundary",
                       executor=SerialExecutor())
        data.update(gather_variables(refs, list(ref_tasks), maps.REFERENCE_FIELDS, dims=(other.dim,)))
    mc = params.monte_carlo
    if mc.enabled:
        ix, iy = maps.subgrid_indices(len(x.values), mc.n_x), maps.subgrid_indices(len(y.values), mc.n_y)
        children = ctx.seed_sequence().spawn(len(x.values) * len(y.values))
        mc_tasks = {f"mc/{i},{j}": maps.MapPoint(
            grid, x.values[i], y.values[j], int(children[i * len(y.values) + j].generate_state(1)[0]),
            mc.n_particles, mc.duration_s, mc.dt_s, mc.plant, mc.center_radius_waists)
            for i in ix for j in iy}
        mx, my = f"{x.dim}_mc", f"{y.dim}_mc"
        results = ctx.map(maps.map_monte_carlo, mc_tasks, desc="Monte Carlo check")
        within = (f"after {mc.duration_s:g} s ({mc.plant} plant)")
        specs = {"survival_fraction": FieldSpec((), "1", f"fraction of {mc.n_particles} particles "
                                                         f"within 3 w0 {within}"),
                 "center_fraction": FieldSpec((), "1", f"fraction of {mc.n_particles} particles within "
                                              f"{mc.center_radius_waists:g} w0 of the equilibrium {within}"),
                 "status": FieldSpec((), "1", fill="")}
        data.update(gather_variables(results, list(mc_tasks), specs, dims=(mx, my),
                                     sizes={mx: ix.size, my: iy.size}, prefix="mc_"))
        coords[mx] = (mx, np.asarray(x.values)[ix], {"units": x.units, "parameter": x.param})
        coords[my] = (my, np.asarray(y.values)[iy], {"units": y.units, "parameter": y.param})
    attrs = {"omega_c_ref_rad_s": omega_c, "omega_ratio": params.omega_ratio,
             "x_parameter": x.param, "y_parameter": y.param, "x_scale": x.scale,
             "y_scale": y.scale, "damping_rate_per_s": model.damping_rate_per_s,
             "setup_name": model.setup.name}
    if mc.enabled:
        attrs.update({"mc_duration_s": mc.duration_s, "mc_n_particles": mc.n_particles,
                      "mc_plant": mc.plant})
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _ratio_scale(ds: xr.Dataset, param: str) -> float:
    """Factor turning an Omega in rad/s into the units of the omega axis."""
    return 1.0 / ds.attrs["omega_c_ref_rad_s"] if param == "omega_ratio" else 1.0


def summarize(ds: xr.Dataset) -> dict:
    x, y = ds.attrs["x_parameter"], ds.attrs["y_parameter"]
    xd, yd = x.replace(".", "_"), y.replace(".", "_")
    stable = ds["stable"].values
    ok = ds["status"].values == PointStatus.OK.value
    out = {"x_parameter": x, "y_parameter": y, **maps.summarize_status(ds["status"].values),
           "stable_fraction": float(stable[ok].mean()) if ok.any() else None,
           "omega_c_ref_rad_s": ds.attrs["omega_c_ref_rad_s"],
           "omega_c_ref_hz": ds.attrs["omega_c_ref_rad_s"] / (2 * math.pi),
           "max_growth_rate_per_s": float(np.nanmax(ds["growth_rate_per_s"].values))
           if ok.any() else None}
    omega_dim = xd if x in maps.STUDY_PARAMETERS else yd if y in maps.STUDY_PARAMETERS else None
    if omega_dim is not None and "omega_c_linearised_rad_s" in ds:
        other = yd if omega_dim == xd else xd
        param = x if omega_dim == xd else y
        st = ds["stable"].transpose(other, omega_dim).values
        grid = ds[omega_dim].values
        lowest = [float(grid[np.argmax(row)]) if row.any() else None for row in st]
        scale = _ratio_scale(ds, param)
        linear = ds["omega_c_linearised_rad_s"].values * scale
        ideal = ds["ideal_trap"].values
        out["lowest_stable_omega_on_grid"] = lowest
        deviation = [abs(lo - li) for lo, li, ok_ in zip(lowest, linear, ideal, strict=True)
                     if ok_ and lo is not None and math.isfinite(li)]
        out["ideal_boundary_max_deviation"] = max(deviation) if deviation else None
        out["grid_step_omega"] = float(np.max(np.diff(grid))) if grid.size > 1 else None
    if "mc_center_fraction" in ds:
        mx, my = f"{xd}_mc", f"{yd}_mc"
        centre = ds["mc_center_fraction"].values
        surv = ds["mc_survival_fraction"].values
        fl = ds["stable"].sel({xd: ds[mx].values, yd: ds[my].values}).values
        mask = np.isfinite(centre)
        agree = ((centre > 0.5) == fl)[mask]
        out["mc_points"] = int(mask.sum())
        out["mc_agreement_fraction"] = float(agree.mean()) if agree.size else None
        out["mc_bounded_off_centre_points"] = int(np.sum(mask & (surv > 0.5) & (centre <= 0.5)))
    return out


def plot(ds: xr.Dataset) -> Figures:
    from matplotlib import colors

    x, y = ds.attrs["x_parameter"], ds.attrs["y_parameter"]
    xd, yd = x.replace(".", "_"), y.replace(".", "_")
    (sx, x_label), (sy, y_label) = _display(x, ds[xd].attrs["units"]), _display(y, ds[yd].attrs["units"])
    xv, yv = ds[xd].values * sx, ds[yd].values * sy
    growth = ds["growth_rate_per_s"].transpose(yd, xd).values
    gamma = max(ds.attrs["damping_rate_per_s"], 1e-300)
    fig, ax = new_figure(figsize=(7, 5), dpi=130)
    finite = growth[np.isfinite(growth)]
    if finite.size:
        vmax = max(float(np.max(np.abs(finite))), gamma)
        norm = colors.SymLogNorm(linthresh=gamma / 2, vmin=-vmax, vmax=vmax, base=10)
        mesh = ax.pcolormesh(xv, yv, growth, cmap="RdBu_r", norm=norm, shading="nearest")
        fig.colorbar(mesh, ax=ax, label=r"growth rate $\max\,\mathrm{Re}\,\mu$ (Floquet exponent) [s$^{-1}$]")
        level_line(ax, xv, yv, ds["stable"].transpose(yd, xd).values, 0.5, colors="k", linewidths=0.8)
    failed = ds["status"].transpose(yd, xd).values != PointStatus.OK.value
    if failed.any():
        gx, gy = np.meshgrid(xv, yv)
        ax.plot(gx[failed], gy[failed], "x", color="0.4", ms=3, label="failed point")

    if "omega_c_closed_form_rad_s" in ds:
        omega_param = x if x in maps.STUDY_PARAMETERS else y
        other = yd if omega_param == x else xd
        scale = _ratio_scale(ds, omega_param) * (sy if omega_param == y else sx)
        ov = ds[other].values * (sx if omega_param == y else sy)
        ideal = ds["ideal_trap"].values
        suffix = "" if ideal.all() else " of the ideal trap (reference)"
        for name, style, label in (("omega_c_closed_form_rad_s", "--", r"closed-form $\Omega_c$ (focus)"),
                                   ("omega_c_linearised_rad_s", ":",
                                    r"rotating-frame boundary at $z_\mathrm{eq}$")):
            curve = ds[name].values * scale
            ov_plot = ov
            if ov.size == 1:  # a single value: draw it across the map
                curve = np.repeat(curve, 2)
                ov_plot = np.array([ov[0], ov[0]])
            if omega_param == y:
                ax.plot(ov_plot, curve, style, color="k", lw=1.6, label=label + suffix)
            else:
                ax.plot(curve, ov_plot, style, color="k", lw=1.6, label=label + suffix)
    if "mc_center_fraction" in ds:
        mx, my = ds[f"{xd}_mc"].values * sx, ds[f"{yd}_mc"].values * sy
        gx, gy = np.meshgrid(mx, my, indexing="ij")
        centre = ds["mc_center_fraction"].values
        surv = ds["mc_survival_fraction"].values
        ok = np.isfinite(centre)
        duration = ds.attrs.get("mc_duration_s", 0)
        sc = ax.scatter(gx[ok], gy[ok], c=centre[ok], cmap="Greys", vmin=0, vmax=1, s=70,
                        edgecolors="gold", linewidths=1.4,
                        label=f"simulator: fraction at the centre after {duration:g} s")
        off = ok & (surv > 0.5) & (centre <= 0.5)
        if off.any():
            ax.plot(gx[off], gy[off], "+", color="gold", ms=9, mew=1.5,
                    label="simulator: bounded off-centre (nonlinear)")
        fig.colorbar(sc, ax=ax, label="fraction at the centre (simulator)", pad=0.01)
    ax.set_xscale("log" if ds.attrs["x_scale"] == "log" else "linear")
    ax.set_yscale("log" if ds.attrs["y_scale"] == "log" else "linear")
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    fixed = "" if (x in maps.STUDY_PARAMETERS or y in maps.STUDY_PARAMETERS) else (
        rf", $\Omega = {ds.attrs['omega_ratio']:g}\,\Omega_c$")
    ax.set_title(f"Floquet stability map ({ds.attrs['setup_name']}{fixed}); black: stability edge",
                 fontsize=9)
    handles, _ = ax.get_legend_handles_labels()
    if handles:  # below the map: a legend inside hides grid points
        fig.legend(fontsize=7, loc="outside lower center", ncols=2)
    return {"stability_map": fig}


#: display of a swept setup value in SI units: (factor, unit shown)
_LAB_UNITS = {"Pa": (1 / PA_PER_MBAR, "mbar"), "Hz": (1e-3, "kHz"), "m": (1e9, "nm")}


def _display(param: str, units: str) -> tuple[float, str]:
    """(factor from the dataset's SI values to the axis, axis label) of a swept parameter."""
    if param == "omega_ratio":
        return 1.0, OMEGA_RATIO
    if param == "omega":
        return 1 / RAD_S_PER_KHZ, r"$\Omega/2\pi$ [kHz]"
    factor, shown = _LAB_UNITS.get(units, (1.0, units))
    return factor, param if units == "1" else f"{param} [{shown}]"


def check(params: MapParams, setup_data: dict) -> None:
    """Every grid value of a setup axis must give a valid setup (checked before computing;
    :func:`~saddlectl.studies.map_tasks.check_grid_setups`)."""
    maps.check_grid_setups({name: getattr(params, name) for name in ("x", "y")}, setup_data)


register(StudyKind("stability_map", "Floquet stability of the lab-frame saddle over two swept "
                   "parameters", MapParams, compute, summarize, plot, check=check))
