"""Study kind ``lqg``: the paper's Fig. 9, LQG feedback cooling checked on the nonlinear plant.

Designs the rotating-frame LTI LQG (isotropic transverse detection) for a few gain settings, runs
the simulator with feedback switched on at ``feedback_on_s`` and compares the stationary
covariance predicted by the linear design (Lyapunov) with the simulated ensemble. The design of
the first gain setting is stored in the dataset for ``saddlectl export-gains``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field, PositiveFloat
from scipy import constants as sc

from saddlectl.control.lqg import RotatingLqgController, design_lti_lqg
from saddlectl.simulator.analysis import natural_frequencies
from saddlectl.simulator.core import simulate, to_rotating_frame
from saddlectl.studies.figures import save_figure
from saddlectl.studies.registry import StudyKind, register

AXES = ("xp", "yp", "z")


class LqgParams(BaseModel):
    """Parameters of an ``lqg`` study."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    omega_ratio: float = Field(default=1.5, gt=0, description="Omega / Omega_c")
    input_weights: tuple[PositiveFloat, ...] = Field(default=(100.0, 300.0, 1000.0), min_length=1,
                                             description="input-weight factors (larger = softer)")
    sample_rate_hz: float = Field(default=50e6, gt=0)
    dt_s: float = Field(default=5e-9, gt=0)
    duration_s: float = Field(default=0.5e-3, gt=0)
    feedback_on_s: float = Field(default=0.05e-3, ge=0)
    stationary_after_s: float = Field(default=0.35e-3, ge=0, description="averaging starts [s]")
    n_particles: int = Field(default=200, ge=1)
    plant: str = "full"
    save_every: int = Field(default=20, ge=1)


def compute(model, params: LqgParams, ctx) -> xr.Dataset:
    omega = params.omega_ratio * model.omega_c_closed_form()
    eq = model.equilibrium_state[:3]
    seeds = ctx.seed_sequence().spawn(len(params.input_weights))
    predicted, simulated, traces, settle = [], [], [], []
    velocity_var = []
    designs = []
    for j, weight in enumerate(ctx.progress(params.input_weights, "LQG designs")):
        design = design_lti_lqg(model, omega, input_weight=weight)
        designs.append(design)
        ctrl = RotatingLqgController(design, params.sample_rate_hz, eq, params.n_particles,
                                     feedback_on_s=params.feedback_on_s)
        ds = simulate(model, omega=omega, duration_s=params.duration_s, dt_s=params.dt_s,
                      n_particles=params.n_particles, seed=int(seeds[j].generate_state(1)[0]),
                      plant=params.plant, controller=ctrl, sample_rate_hz=params.sample_rate_hz,
                      save_every=params.save_every)
        rot = to_rotating_frame(ds)
        rel = rot["position"].values - eq
        late = ds["time"].values >= params.stationary_after_s
        simulated.append(np.nanmean(rel[late] ** 2, axis=(0, 1)))
        velocity_var.append(np.nanmean(rot["velocity"].values[late] ** 2, axis=(0, 1)))
        cov = design.closed_loop_covariance()
        predicted.append(np.diag(cov)[:3])
        energy = np.nansum(np.nanmean(rel**2, axis=1), axis=1)
        target = 1.1 * np.trace(cov[:3, :3])
        after = np.nonzero((ds["time"].values >= params.feedback_on_s) & (energy <= target))[0]
        settle.append(ds["time"].values[after[0]] - params.feedback_on_s if after.size else np.nan)
        traces.append(ds["position"].values[:, : min(3, params.n_particles)] - eq)
    a, _ = model.rotating_frame_matrices(omega)
    nu = natural_frequencies(a, omega)["rotating"]
    mode_omega = np.array([nu[0], nu[1], np.sqrt(-a[5, 2])])
    kinetic_t = model.mass_kg * np.array(velocity_var) / sc.k
    occupation = sc.k * kinetic_t / (sc.hbar * mode_omega) - 0.5
    time = ds["time"].values
    out = xr.Dataset(
        {
            "predicted_variance_m2": (("input_weight", "rot_axis"), np.array(predicted),
                                      {"units": "m^2"}),
            "simulated_variance_m2": (("input_weight", "rot_axis"), np.array(simulated),
                                      {"units": "m^2"}),
            "kinetic_temperature_K": (("input_weight", "rot_axis"), kinetic_t, {"units": "K"}),
            "occupation": (("input_weight", "rot_axis"), occupation, {"units": "1",
                           "long_name": "k_B T / (hbar omega) - 1/2 with the mode frequencies"}),
            "settling_time_s": (("input_weight",), np.array(settle), {"units": "s"}),
            "trace_position_m": (("input_weight", "time", "sample_particle", "axis"),
                                 np.array(traces), {"units": "m", "long_name": "lab x, y, z - eq"}),
            "mode_frequency_rad_s": (("rot_axis",), mode_omega, {"units": "rad/s"}),
        },
        coords={"input_weight": ("input_weight", np.asarray(params.input_weights), {"units": "1"}),
                "rot_axis": ("rot_axis", list(AXES), {"units": "1"}),
                "time": ("time", time, {"units": "s"}),
                "sample_particle": ("sample_particle", np.arange(traces[0].shape[1]),
                                    {"units": "1"}),
                "axis": ("axis", ["x", "y", "z"], {"units": "1"})},
        attrs={"omega_rad_s": omega, "feedback_on_s": params.feedback_on_s,
               "sample_rate_hz": params.sample_rate_hz, "n_particles": params.n_particles,
               "plant": params.plant},
    )
    from saddlectl.control.design import as_gain_design
    from saddlectl.io.design_dataset import design_to_dataset

    stored = design_to_dataset(as_gain_design(designs[0], equilibrium_m=tuple(float(v) for v in eq),
                                              theta0_rad=0.0))
    return xr.merge([out, stored], combine_attrs="no_conflicts")


def summarize(ds: xr.Dataset) -> dict:
    ratio = (ds["simulated_variance_m2"] / ds["predicted_variance_m2"]).values
    return {
        "omega_rad_s": ds.attrs["omega_rad_s"],
        "input_weights": ds["input_weight"].values.tolist(),
        "variance_ratio_simulated_over_predicted": {
            f"{w:g}": dict(zip(AXES, r.tolist(), strict=True))
            for w, r in zip(ds["input_weight"].values, ratio, strict=True)},
        "max_relative_covariance_error": float(np.max(np.abs(ratio - 1))),
        "settling_time_s": ds["settling_time_s"].values.tolist(),
        "kinetic_temperature_K": ds["kinetic_temperature_K"].values.tolist(),
        "occupation": ds["occupation"].values.tolist(),
    }


def plot(ds: xr.Dataset, out: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    t_us = ds["time"] * 1e6
    fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True, constrained_layout=True)
    first = ds["trace_position_m"].isel(input_weight=0, sample_particle=0)
    for ax, name in zip(axes, ("x", "y", "z"), strict=True):
        ax.plot(t_us, first.sel(axis=name) * 1e9, lw=0.5)
        ax.axvline(ds.attrs["feedback_on_s"] * 1e6, color="C3", ls="--")
        ax.set_ylabel(f"{name} - eq [nm]")
    axes[-1].set_xlabel("time [us]")
    axes[0].set_title("LQG feedback switched on at the dashed line (lab frame)")
    path_a = save_figure(fig, out / "fig9a_traces.png")

    fig, ax = plt.subplots(figsize=(4.5, 4.5), constrained_layout=True)
    late = ds["time"] >= ds["time"].values[-1] * 0.7
    for w in ds["input_weight"].values:
        tr = ds["trace_position_m"].sel(input_weight=w, sample_particle=0).isel(time=late.values)
        ax.plot(tr.sel(axis="x") * 1e9, tr.sel(axis="y") * 1e9, lw=0.4, label=f"input weight {w:g}")
    ax.set_aspect("equal")
    ax.set_xlabel("x [nm]")
    ax.set_ylabel("y [nm]")
    ax.legend(fontsize=7)
    path_b = save_figure(fig, out / "fig9b_transverse.png")
    return [path_a, path_b]


register(StudyKind("lqg", "rotating-frame LQG cooling on the simulator (paper Fig. 9), with "
                   "stored gains", LqgParams, compute, summarize, plot))
