"""Study kind ``lens_vs_paraxial``: the real lens (vectorial focus) against the paraxial LG model.

For each filling factor f0 = w_pupil / (f NA), behind the setup's NA (``aperture: true``) and
unclipped (``false``), in linear (the setup's) and circular polarisation, with the gradient force
only and with the scattering force (a weakly focusing lens may not hold the particle axially:
status "failed: no axial equilibrium"): the focus of the vectorial model
(:func:`saddlectl.stability.lens.lens_point`: transmission, orientation-averaged focal frequencies,
Omega_c of the average shape, for linear polarisation the Floquet threshold and growth map), with
the paraxial model of the same setup as the reference and the filling factor where the saddle
stops (:func:`~saddlectl.stability.lens.saddle_limit`); the feasibility window of the lens
(:func:`~saddlectl.stability.lens.setup_lens_window`) behind the setup's NA and the
``window_numerical_apertures``.

Monte Carlo check (``monte_carlo``): at a few (aperture, f0, polarisation, Omega / Omega_c)
cases the nonlinear plant with the vectorial field (its polynomial force surrogate, error stated
per case) runs an ensemble started in the predicted periodic state at theta = 0
(:func:`saddlectl.verification.monte_carlo.periodic_state_check`): its lab variances against the
periodic Lyapunov solution (sigma from the spread of per-particle time averages), its survival
against the predicted mean-square growth rate. The default cases include a rotation rate between
the average-shape threshold and the Floquet threshold of linear polarisation (unclipped paper
beam): there x loses the particle and circular keeps it. The tasks are in
:mod:`saddlectl.studies.lens_tasks`.
"""

from __future__ import annotations

import itertools
import json
import math
from typing import Annotated, Literal

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field, model_validator

from saddlectl.stability.lens import paraxial_reference, saddle_limit
from saddlectl.studies.figures import OMEGA_RATIO, RAD_S_PER_KHZ, Figures, new_figure
from saddlectl.studies.lens_tasks import (
    FOCUS_FIELDS,
    LensTask,
    case_label,
    lens_task,
    monte_carlo_variables,
    window_variables,
)
from saddlectl.studies.param_checks import OmegaRatio, check_steps
from saddlectl.studies.registry import StudyKind, register
from saddlectl.studies.task_fields import gather_variables

#: f0 = w_pupil / (f NA), as ``beam.focusing.filling_factor`` of the setup schema allows it
FillingFactor = Annotated[float, Field(gt=0, le=10.0, allow_inf_nan=False)]
#: the pupil polarisations the study compares (``laser.polarization`` by name)
PolarizationName = Literal["x", "y", "circular"]


def _distinct(name: str, values, label=str) -> None:
    """Refuse repeated entries of ``values`` (they index the tasks and the dataset)."""
    labels = [label(v) for v in values]
    for i, text in enumerate(labels):
        if text in labels[:i]:
            raise ValueError(f"{name}.{i}: got {values[i]!r}, repeating an earlier entry; expected "
                             "distinct values")


class MonteCarloCase(BaseModel):
    """One Monte Carlo point of the nonlinear plant with the vectorial field."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    aperture: bool
    filling_factor: FillingFactor
    polarization: PolarizationName
    omega_ratio: OmegaRatio = Field(description="Omega / Omega_c of the average shape (closed form)")


class MonteCarloParams(BaseModel):
    """The Monte Carlo check: cases, ensemble, duration and step."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    cases: tuple[MonteCarloCase, ...] = Field(min_length=1, default=(
        MonteCarloCase(aperture=False, filling_factor=1.0, polarization="x", omega_ratio=1.5),
        MonteCarloCase(aperture=False, filling_factor=1.0, polarization="x", omega_ratio=1.075),
        MonteCarloCase(aperture=False, filling_factor=1.0, polarization="circular", omega_ratio=1.075),
        MonteCarloCase(aperture=True, filling_factor=0.6, polarization="x", omega_ratio=1.5)))
    n_particles: int = Field(default=300, ge=2)
    duration_s: float = Field(default=3e-4, gt=0)
    dt_s: float = Field(default=5e-9, gt=0)
    save_every: int = Field(default=20, ge=1)

    @model_validator(mode="after")
    def _cases(self):
        _distinct("cases", self.cases, lambda c: case_label(c))
        check_steps("duration_s", self.duration_s, "dt_s * save_every", self.dt_s * self.save_every)
        return self


class LensParams(BaseModel):
    """Parameters of a ``lens_vs_paraxial`` study."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    filling_factors: tuple[FillingFactor, ...] = Field(
        default=(0.4, 0.5, 0.6, 0.7, 0.8, 1.0, 1.2, 1.5, 2.0), min_length=1,
        description="f0 = w_pupil / (f NA) of the pupil field")
    apertures: tuple[bool, ...] = Field(default=(True, False), min_length=1,
                                        description="clipped at the NA (true) and unclipped (false)")
    polarizations: tuple[PolarizationName, ...] = Field(default=("x", "circular"), min_length=1)
    window_numerical_apertures: tuple[float, ...] = Field(
        default=(0.5, 0.6, 0.7, 0.8, 0.9), min_length=1,
        description="NAs of the feasibility-window figure (the setup's NA is always included)")
    floquet: bool = Field(default=True, description="Floquet threshold and map for linear polarisation")
    map_omega_ratios: tuple[OmegaRatio, ...] = Field(
        default=tuple(np.round(np.linspace(0.6, 2.0, 29), 4).tolist()), min_length=1,
        description="Omega / Omega_c (average shape) of the Floquet map")
    monte_carlo: MonteCarloParams | None = Field(
        default=MonteCarloParams(), description="the check on the nonlinear plant (null: none)")

    @model_validator(mode="after")
    def _grids(self):
        _distinct("filling_factors", self.filling_factors, lambda f: f"{f:g}")
        _distinct("apertures", self.apertures)
        _distinct("polarizations", self.polarizations)
        _distinct("map_omega_ratios", self.map_omega_ratios)
        _distinct("window_numerical_apertures", self.window_numerical_apertures, lambda a: f"{a:g}")
        for i, na in enumerate(self.window_numerical_apertures):
            if not 0 < na < 1:
                raise ValueError(f"window_numerical_apertures.{i}: got {na!r}, expected a number in (0, 1)")
        return self


#: the force models of every point: gradient only, and with the scattering force
FORCES = ("gradient", "with_scattering")


def compute(model, params: LensParams, ctx) -> xr.Dataset:
    base_data = model.setup.model_dump(mode="json")
    base_data["beam"]["focusing"]["model"] = "vectorial"
    base_data["forces"]["scattering"] = False  # the Monte Carlo cases: gradient force only
    base = json.dumps(base_data)
    f0s, aps, pols = params.filling_factors, params.apertures, params.polarizations
    shape = (len(FORCES), len(aps), len(pols), len(f0s))
    tasks = {f"{FORCES[s]}/{int(aps[i])}/{pols[j]}/{f0s[k]:g}": LensTask(
        base, (("beam.focusing.filling_factor", float(f0s[k])), ("beam.focusing.aperture", aps[i]),
               ("laser.polarization", pols[j]), ("forces.scattering", bool(s))),
        tuple(params.map_omega_ratios), params.floquet) for s, i, j, k in np.ndindex(shape)}
    dims = ("force", "aperture", "polarization", "filling_factor")
    points = gather_variables(ctx.map(lens_task, tasks, desc="lens points"), list(tasks), FOCUS_FIELDS,
                              dims=dims, sizes={**dict(zip(dims, shape, strict=True)), "axis": 3,
                                                "omega_ratio": len(params.map_omega_ratios)})
    paraxial = paraxial_reference(model.setup)
    nas = sorted({*params.window_numerical_apertures, model.setup.laser.numerical_aperture})
    window_vars, window_coords = window_variables(ctx, base, nas)
    mc_vars, mc_coords = ({}, {}) if params.monte_carlo is None else monte_carlo_variables(
        ctx, base, params.monte_carlo)
    return xr.Dataset(
        {**points, **mc_vars, **window_vars},
        coords={"force": ("force", list(FORCES), {"units": "1"}),
                "aperture": ("aperture", np.array(aps, dtype=bool), {"units": "1"}),
                "polarization": ("polarization", list(pols), {"units": "1"}),
                "filling_factor": ("filling_factor", np.array(f0s, float), {"units": "1"}),
                "axis": ("axis", ["x", "y", "z"], {"units": "1"}),
                "omega_ratio": ("omega_ratio", np.array(params.map_omega_ratios), {"units": "1"}),
                **mc_coords, **window_coords},
        attrs={"numerical_aperture": model.setup.laser.numerical_aperture,
               "paraxial_omega_rad_s": paraxial[0], "paraxial_omega_c_rad_s": paraxial[1],
               "monte_carlo": "none" if params.monte_carlo is None else (
                   f"{params.monte_carlo.n_particles} particles, {params.monte_carlo.duration_s:g} s, "
                   f"dt {params.monte_carlo.dt_s:g} s, full plant with the vectorial force surrogate, "
                   "started in the predicted state; variances averaged over the run")},
    )


def summarize(ds: xr.Dataset) -> dict:
    out = {"numerical_aperture": ds.attrs["numerical_aperture"],
           "paraxial": {"omega_hz": [w / (2 * math.pi) for w in ds.attrs["paraxial_omega_rad_s"]],
                        "omega_c_hz": ds.attrs["paraxial_omega_c_rad_s"] / (2 * math.pi)},
           "monte_carlo": {"method": ds.attrs["monte_carlo"], "cases": _monte_carlo_summary(ds)},
           "cases": {}}
    na = ds.attrs["numerical_aperture"]
    at_na = ds.sel(window_na=na)
    out["saddle_filling_factor_max"] = float(at_na["saddle_filling_factor_max"])
    out["axial_equilibrium_filling_factor_min"] = float(at_na["axial_equilibrium_filling_factor_min"])
    out["window"] = {f"{v:g}": {"saddle_filling_factor_max": float(ds["saddle_filling_factor_max"][i]),
                                "axial_equilibrium_filling_factor_min": float(
                                    ds["axial_equilibrium_filling_factor_min"][i])}
                     for i, v in enumerate(ds["window_na"].values)}
    f0s = ds["filling_factor"].values
    for force, a, p in itertools.product(ds["force"].values, ds["aperture"].values,
                                         ds["polarization"].values):
        sel = ds.sel(force=force, aperture=a, polarization=p)
        key = f"{'aperture' if a else 'unclipped'}/{p}" + ("" if force == "gradient" else f"/{force}")
        out["cases"][key] = {
            "saddle_limit_filling_factor": saddle_limit(f0s, sel["omega_x2"].values),
            "by_filling_factor": {
                f"{f:g}": {"transmission": float(sel["transmission"].values[k]),
                           "omega_hz": (sel["omega_rad_s"].values[k] / (2 * math.pi)).tolist(),
                           "omega_c_hz": float(sel["omega_c_rad_s"].values[k]) / (2 * math.pi),
                           "z_eq_m": float(sel["z_eq_m"].values[k]),
                           "omega_c_floquet_hz": float(sel["omega_c_floquet_rad_s"].values[k])
                           / (2 * math.pi),
                           "status": str(sel["status"].values[k])}
                for k, f in enumerate(f0s)}}
    return out


def _monte_carlo_summary(ds: xr.Dataset) -> dict:
    """Per Monte Carlo case: survival against the predicted growth, simulated / predicted variances."""
    if "mc_case" not in ds.coords:
        return {}
    out = {}
    for label in ds["mc_case"].values:
        sel = ds.sel(mc_case=label)
        pred, sim = sel["mc_predicted_var_m2"].values, sel["mc_simulated_var_m2"].values
        growth = float(sel["mc_predicted_growth_per_s"])
        out[str(label)] = {
            "omega_hz": float(sel["mc_omega_rad_s"]) / (2 * math.pi),
            "predicted_growth_per_s": growth,
            "predicted_stable": bool(growth < 0),
            "survival_fraction": float(sel["mc_survival"]),
            "simulated_variance_m2": sim.tolist(), "predicted_variance_m2": pred.tolist(),
            "simulated_over_predicted": (sim / pred).tolist(),
            "sigma_of_ratio": (sel["mc_sigma_var_m2"].values / pred).tolist(),
            "surrogate_error": float(sel["mc_surrogate_error"]),
            "status": str(sel["mc_status"].values)}
    return out


def plot(ds: xr.Dataset) -> Figures:
    f0s = ds["filling_factor"].values
    n_panels = 5 if "mc_case" in ds.coords else 4
    fig, axes = new_figure(figsize=(4.7 * n_panels, 4.2), nrows=1, ncols=n_panels)
    styles = {True: "-", False: "--"}
    gradient = ds.sel(force="gradient")
    for a in ds["aperture"].values:
        for j, p in enumerate(ds["polarization"].values):
            sel = gradient.sel(aperture=a, polarization=p)
            label = f"{'NA ' + format(ds.attrs['numerical_aperture'], 'g') if a else 'unclipped'}, {p}"
            for k, name in enumerate(("$x'$ (anti-trapping)", "$y'$", "$z$")):
                axes[0].plot(f0s, sel["omega_rad_s"].values[:, k] / RAD_S_PER_KHZ, styles[bool(a)],
                             marker=".", color=f"C{k}", alpha=1.0 if j == 0 else 0.5,
                             label=f"{name}: {label}" if j == 0 or k == 0 else None)
            closed = np.where(sel["omega_c_rad_s"].values > 0, sel["omega_c_rad_s"].values, np.nan)
            axes[1].plot(f0s, closed / RAD_S_PER_KHZ, styles[bool(a)], marker=".",
                         color=f"C{j}", label=f"closed form, {label}")
            if p != "circular":
                axes[1].plot(f0s, sel["omega_c_floquet_rad_s"].values / RAD_S_PER_KHZ, styles[bool(a)],
                             marker="x", color="C3", label=f"Floquet, {label}")
    for k in range(3):
        axes[0].axhline(ds.attrs["paraxial_omega_rad_s"][k] / RAD_S_PER_KHZ, color=f"C{k}", ls=":", lw=1)
    axes[1].axhline(ds.attrs["paraxial_omega_c_rad_s"] / RAD_S_PER_KHZ, color="k", ls=":", lw=1,
                    label="paraxial model")
    axes[0].axhline(0, color="k", lw=0.6)
    axes[0].set(xlabel="filling factor $f_0$",
                ylabel=r"orientation-averaged $\omega/2\pi$ [kHz]",
                title="focal frequencies (dotted: paraxial)")
    axes[1].set(xlabel="filling factor $f_0$", ylabel=r"$\Omega_c/2\pi$ [kHz]",
                title="rotation threshold (none: no saddle)")
    axes[0].legend(fontsize=6)
    axes[1].legend(fontsize=6)
    linear = [p for p in ds["polarization"].values if p != "circular"]
    if linear:
        sel = gradient.sel(aperture=ds["aperture"].values[0], polarization=linear[0])
        growth = sel["growth_per_s"].values.T
        mesh = axes[2].pcolormesh(f0s, ds["omega_ratio"].values, np.sign(growth) * np.log10(
            1 + np.abs(growth)), cmap="RdBu_r", shading="nearest")
        fig.colorbar(mesh, ax=axes[2], label=r"$\mathrm{sign}(g)\,\log_{10}(1 + |g| \cdot 1\,\mathrm{s})$")
        axes[2].set(xlabel="filling factor $f_0$", ylabel=f"{OMEGA_RATIO} (average shape)",
                    title=f"Floquet growth rate $g$, polarisation {linear[0]}")
    _plot_window(axes[3], ds)
    if n_panels == 5:
        _plot_monte_carlo(axes[4], ds)
    return {"lens_vs_paraxial": fig}


def _plot_window(ax, ds: xr.Dataset) -> None:
    """The feasibility window over NA: a saddle below f0_max, an axial equilibrium above f0_min."""
    nas = ds["window_na"].values
    f_max = ds["saddle_filling_factor_max"].values
    f_min = ds["axial_equilibrium_filling_factor_min"].values
    ax.plot(nas, f_max, "o-", color="C0", label=r"saddle below $f_{0,\max}$")
    ax.plot(nas, f_min, "s-", color="C3", label=r"axial equilibrium above $f_{0,\min}$ (scattering)")
    ax.fill_between(nas, f_min, f_max, where=np.isfinite(f_min), color="C2", alpha=0.3, label="window")
    ax.set(xlabel="numerical aperture (clipped)", ylabel="filling factor $f_0$",
           title="feasibility window of the lens")
    ax.legend(fontsize=6)


def _plot_monte_carlo(ax, ds: xr.Dataset) -> None:
    """Simulated / predicted lab variances per case (with sigma), survival and predicted stability."""
    labels = [str(v) for v in ds["mc_case"].values]
    ratio = ds["mc_simulated_var_m2"].values / ds["mc_predicted_var_m2"].values
    sigma = ds["mc_sigma_var_m2"].values / ds["mc_predicted_var_m2"].values
    for k, name in enumerate("xyz"):
        ax.errorbar(np.arange(len(labels)) + 0.1 * (k - 1), ratio[:, k], yerr=sigma[:, k], fmt="o",
                    color=f"C{k}", label=rf"$\langle {name}^2\rangle$")
    ax.axhline(1.0, color="k", lw=0.6)
    ticks = [f"{label}\nsurvival {s:.2f}, {'stable' if g < 0 else 'unstable'}" for label, s, g in zip(
        labels, ds["mc_survival"].values, ds["mc_predicted_growth_per_s"].values, strict=True)]
    ax.set_xticks(np.arange(len(labels)), ticks, fontsize=5.5, rotation=20, ha="right")
    ax.set(ylabel="simulated / predicted variance", ylim=(0.8, 1.2),
           title="nonlinear plant (vectorial field) vs periodic theory")
    ax.legend(fontsize=7)


register(StudyKind("lens_vs_paraxial", "vectorial lens (Richards-Wolf) against the paraxial model: "
                   "focal frequencies, Omega_c and the Floquet threshold against the filling factor",
                   LensParams, compute, summarize, plot))
