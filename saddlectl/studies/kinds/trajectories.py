"""Study kind ``trajectories``: the paper's Fig. 4, lab-frame trajectories over the intensity map."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field, model_validator

from saddlectl.errors import SolverError
from saddlectl.physics.field import NUMPY, intensity
from saddlectl.simulator.core import simulate
from saddlectl.studies.executors import TaskFailure
from saddlectl.studies.figures import OMEGA_RATIO, Figures, new_figure
from saddlectl.studies.param_checks import OmegaRatioOrZero, Plant, check_before, check_steps
from saddlectl.studies.payloads import model_of, setup_json
from saddlectl.studies.registry import StudyKind, register


class TrajectoryParams(BaseModel):
    """Parameters of a ``trajectories`` study."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    omega_ratios: tuple[OmegaRatioOrZero, ...] = Field(default=(0.1, 0.5, 1.0), min_length=1)
    plant: Plant = "full"
    n_particles: int = Field(default=1, ge=1)
    duration_s: float = Field(default=10e-3, gt=0)
    show_last_s: float = Field(default=0.4e-3, gt=0, description="window drawn [s]")
    dt_s: float = Field(default=20e-9, gt=0, description="integrator step [s] (20 ns: within the "
                        "steps step_convergence verifies in the three regimes)")
    save_every: int = Field(default=20, ge=1)
    map_extent_waists: float = Field(default=2.0, gt=0, le=20, description="half-width of the "
                                     "intensity map [w0]")

    @model_validator(mode="after")
    def _windows(self):
        saved = self.dt_s * self.save_every
        check_steps("duration_s", self.duration_s, "dt_s * save_every", saved)
        check_before("show_last_s", self.show_last_s, "duration_s", self.duration_s, strict=False)
        check_steps("show_last_s", self.show_last_s, "dt_s * save_every", saved)
        return self


@dataclass(frozen=True)
class TrajectoryRun:
    """Task payload of ``trajectories``: the run at one rotation rate."""

    setup_json: str
    omega_rad_s: float
    plant: str
    n_particles: int
    duration_s: float
    dt_s: float
    save_every: int
    seed: int


def trajectory_task(run: TrajectoryRun) -> dict:
    """The run's ``time`` [s], ``position`` [m], ``theta`` [rad], ``survived`` and
    ``escape_time`` [s] (a task)."""
    ds = simulate(model_of(run.setup_json), omega=run.omega_rad_s, duration_s=run.duration_s,
                  dt_s=run.dt_s, n_particles=run.n_particles, plant=run.plant, seed=run.seed,
                  save_every=run.save_every)
    return {name: ds[name].values for name in ("time", "position", "theta", "survived",
                                               "escape_time")}


def compute(model, params: TrajectoryParams, ctx) -> xr.Dataset:
    omega_c = model.omega_c_closed_form()
    seeds = ctx.seed_sequence().spawn(len(params.omega_ratios))
    text = setup_json(model)
    tasks = {f"run/{j}": TrajectoryRun(text, ratio * omega_c, params.plant, params.n_particles,
                                       params.duration_s, params.dt_s, params.save_every,
                                       int(seeds[j].generate_state(1)[0]))
             for j, ratio in enumerate(params.omega_ratios)}
    # a failed run fails the study: the figure needs every trajectory
    runs = [_raise_failure(r) for r in ctx.map(trajectory_task, tasks, desc="trajectories").values()]
    w0 = model.beam.waist_m
    g = np.linspace(-params.map_extent_waists * w0, params.map_extent_waists * w0, 151)
    xx, yy = np.meshgrid(g, g)
    theta_end = np.array([float(r["theta"][-1]) for r in runs])
    maps = np.array([intensity(model.beam, xx, yy, model.z_eq_m, th, NUMPY) for th in theta_end])
    return xr.Dataset(
        {"position": (("omega_ratio", "time", "particle", "axis"),
                      np.stack([r["position"] for r in runs]), {"units": "m"}),
         "survived": (("omega_ratio", "particle"), np.stack([r["survived"] for r in runs]),
                      {"units": "1"}),
         "escape_time": (("omega_ratio", "particle"),
                         np.stack([r["escape_time"] for r in runs]), {"units": "s"}),
         "intensity_map": (("omega_ratio", "y", "x"), maps,
                           {"units": "W/m^2", "long_name": "intensity at z_eq at the last time"})},
        coords={"omega_ratio": ("omega_ratio", np.asarray(params.omega_ratios), {"units": "1"}),
                "time": ("time", runs[0]["time"], {"units": "s"}),
                "particle": ("particle", np.arange(params.n_particles), {"units": "1"}),
                "axis": ("axis", ["x", "y", "z"], {"units": "1"}),
                "x": ("x", g, {"units": "m"}), "y": ("y", g, {"units": "m"})},
        attrs={"omega_c_rad_s": omega_c, "waist_m": w0, "show_last_s": params.show_last_s,
               "plant": params.plant, "dt_s": params.dt_s},
    )


def _raise_failure(result):
    if isinstance(result, TaskFailure):
        raise SolverError(f"trajectories: the run {result.key} failed ({result.message})")
    return result


def summarize(ds: xr.Dataset) -> dict:
    out = {}
    for ratio in ds["omega_ratio"].values:
        pos = ds["position"].sel(omega_ratio=ratio).values
        r = np.hypot(pos[..., 0], pos[..., 1])
        out[f"{ratio:g}"] = {
            "survival_fraction": float(ds["survived"].sel(omega_ratio=ratio).mean()),
            "final_mean_radius_m": float(np.nanmean(r[-1])) if np.isfinite(r[-1]).any() else None,
        }
    return {"omega_c_rad_s": ds.attrs["omega_c_rad_s"], "regimes": out, "dt_s": ds.attrs["dt_s"]}


def plot(ds: xr.Dataset) -> Figures:
    n = ds.sizes["omega_ratio"]
    w0 = ds.attrs["waist_m"]
    fig, axes = new_figure(figsize=(3.6 * n, 3.6), nrows=1, ncols=n, squeeze=False)
    for ax, ratio in zip(axes[0], ds["omega_ratio"].values, strict=True):
        m = ds["intensity_map"].sel(omega_ratio=ratio)
        ax.pcolormesh(ds["x"] / w0, ds["y"] / w0, m / m.max(), cmap="Greys_r", shading="auto")
        pos = ds["position"].sel(omega_ratio=ratio).values[:, 0]
        valid = np.nonzero(np.isfinite(pos[:, 0]))[0]
        t = ds["time"].values
        if valid.size:
            end = t[valid[-1]]
            sel = valid[t[valid] >= end - ds.attrs["show_last_s"]]
            ax.plot(pos[sel, 0] / w0, pos[sel, 1] / w0, lw=0.6, color="C1")
        escaped = not bool(ds["survived"].sel(omega_ratio=ratio).values[0])
        ax.set_title(f"{OMEGA_RATIO} = {ratio:g}" + (" (escapes)" if escaped else ""))
        ax.set_xlim(ds["x"].values[0] / w0, ds["x"].values[-1] / w0)
        ax.set_ylim(ds["y"].values[0] / w0, ds["y"].values[-1] / w0)
        ax.set_aspect("equal")
        ax.set_xlabel("$x/w_0$")
    axes[0][0].set_ylabel("$y/w_0$")
    return {"fig4_regimes": fig}


register(StudyKind("trajectories", "lab-frame trajectories over the intensity map (paper Fig. 4)",
                   TrajectoryParams, compute, summarize, plot))
