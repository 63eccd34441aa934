"""Study kind ``radius_vs_omega``: the paper's Fig. 5, mean radial position against Omega / Omega_c."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field, model_validator

from saddlectl.studies.executors import TaskFailure
from saddlectl.studies.figures import OMEGA_RATIO, Figures, new_figure
from saddlectl.studies.param_checks import OmegaRatioOrZero, Plant, check_before, check_steps
from saddlectl.studies.payloads import model_of, setup_json
from saddlectl.studies.registry import StudyKind, register
from saddlectl.verification.ensemble_runs import radius_point


class RadiusParams(BaseModel):
    """Parameters of a ``radius_vs_omega`` study."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    omega_ratios: tuple[OmegaRatioOrZero, ...] = Field(min_length=1,
                                                       description="Omega / Omega_c values")
    plants: tuple[Plant, ...] = Field(default=("linear", "full"), min_length=1)
    n_runs: int = Field(default=20, ge=1, description="particles (runs) per point")
    duration_s: float = Field(default=10e-3, gt=0, description="simulated time per run [s]")
    dt_s: Annotated[float, Field(gt=0)] | Literal["auto"] = Field(
        default="auto", description="integrator step [s]; 'auto': simulate's accuracy-chosen "
        "step per rate (verified by the step_convergence study)")
    average_last_s: float = Field(default=1e-3, gt=0, description="averaging window at the end [s]")
    save_every: int = Field(default=100, ge=1)

    @model_validator(mode="after")
    def _windows(self):
        # an "auto" step depends on the rate: simulate chooses and checks it per point
        saved = None if self.dt_s == "auto" else self.dt_s * self.save_every
        if saved is not None:
            check_steps("duration_s", self.duration_s, "dt_s * save_every", saved)
        check_before("average_last_s", self.average_last_s, "duration_s", self.duration_s,
                     strict=False)
        if saved is not None:
            check_steps("average_last_s", self.average_last_s, "dt_s * save_every", saved)
        return self


@dataclass(frozen=True)
class RadiusPoint:
    """Task payload of ``radius_vs_omega``: one (plant, Omega) ensemble."""

    setup_json: str
    omega_rad_s: float
    plant: str
    n_runs: int
    duration_s: float
    dt_s: float | str
    average_last_s: float
    save_every: int
    seed: int


def radius_task(point: RadiusPoint) -> list[float]:
    """``[mean radius of survivors [m], survival fraction, integrator step [s]]`` of one point (a task)."""
    mean_radius, survival, step = radius_point(
        model_of(point.setup_json), omega_rad_s=point.omega_rad_s, plant=point.plant,
        n_particles=point.n_runs, duration_s=point.duration_s, dt_s=point.dt_s,
        average_last_s=point.average_last_s, save_every=point.save_every, seed=point.seed)
    return [mean_radius, survival, step]


def compute(model, params: RadiusParams, ctx) -> xr.Dataset:
    omega_c = model.omega_c_closed_form()
    shape = (len(params.plants), len(params.omega_ratios))
    mean_radius = np.full(shape, np.nan)
    survival = np.zeros(shape)
    steps = np.zeros(shape)
    seeds = ctx.seed_sequence().spawn(shape[0] * shape[1])
    text = setup_json(model)
    tasks = {f"point/{i}/{j}": RadiusPoint(
        text, params.omega_ratios[j] * omega_c, params.plants[i], params.n_runs, params.duration_s,
        params.dt_s, params.average_last_s, params.save_every,
        int(seeds[i * shape[1] + j].generate_state(1)[0]))
        for i in range(shape[0]) for j in range(shape[1])}
    results = ctx.map(radius_task, tasks, desc="radius vs Omega")
    for k, result in enumerate(results.values()):
        if not isinstance(result, TaskFailure):
            ij = divmod(k, shape[1])
            mean_radius[ij], survival[ij], steps[ij] = result
    return xr.Dataset(
        {"mean_radius_m": (("plant", "omega_ratio"), mean_radius, {"units": "m",
                           "long_name": "mean radial position over the last window, survivors"}),
         "survival_fraction": (("plant", "omega_ratio"), survival, {"units": "1"}),
         "dt_s": (("plant", "omega_ratio"), steps, {"units": "s", "long_name": "integrator step"})},
        coords={"plant": ("plant", list(params.plants), {"units": "1"}),
                "omega_ratio": ("omega_ratio", np.asarray(params.omega_ratios), {"units": "1"})},
        attrs={"omega_c_rad_s": omega_c, "waist_m": model.beam.waist_m,
               "peak_position_x_m": model.peak_positions()[0], "duration_s": params.duration_s,
               "n_runs": params.n_runs},
    )


def summarize(ds: xr.Dataset) -> dict:
    thresholds = {}
    for plant in ds["plant"].values:
        frac = ds["survival_fraction"].sel(plant=plant).values
        ratios = ds["omega_ratio"].values
        stable_above = [r for k, r in enumerate(ratios) if np.all(frac[k:] == 1.0)]
        thresholds[str(plant)] = float(min(stable_above)) if stable_above else None
    return {"omega_c_rad_s": ds.attrs["omega_c_rad_s"],
            "threshold_omega_ratio": thresholds,
            "survival_fraction": {str(p): ds["survival_fraction"].sel(plant=p).values.tolist()
                                  for p in ds["plant"].values},
            "omega_ratios": ds["omega_ratio"].values.tolist(),
            "dt_s": {str(p): ds["dt_s"].sel(plant=p).values.tolist() for p in ds["plant"].values}}


def plot(ds: xr.Dataset) -> Figures:
    fig, (a1, a2) = new_figure(figsize=(6, 5.5), nrows=2, ncols=1, sharex=True)
    for plant in ds["plant"].values:
        a1.plot(ds["omega_ratio"], ds["mean_radius_m"].sel(plant=plant) / ds.attrs["waist_m"], "o-",
                label=f"{plant} plant")
        a2.plot(ds["omega_ratio"], ds["survival_fraction"].sel(plant=plant), "o-")
    a1.axhline(ds.attrs["peak_position_x_m"] / ds.attrs["waist_m"], color="k", ls=":",
               label="bright peak $x'$")
    a1.set_ylabel(r"$\langle r\rangle/w_0$ (survivors)")
    a1.legend(fontsize=8)
    a2.set_ylabel("survival fraction")
    a2.set_xlabel(OMEGA_RATIO)
    return {"fig5_radius_vs_omega": fig}


register(StudyKind("radius_vs_omega", "mean radial position and survival against Omega/Omega_c "
                   "(paper Fig. 5)", RadiusParams, compute, summarize, plot))
