"""Study kind ``lqg``: the paper's Fig. 9, LQG feedback cooling checked on the nonlinear plant.

Designs the rotating-frame LTI LQG (isotropic transverse detection) for a few gain settings, runs
the simulator with feedback switched on at ``feedback_on_s`` and compares the stationary
covariance predicted by the linear design (Lyapunov) with the simulated ensemble. Cooling is
reported as lab-frame kinetic temperatures (``*_lab``, averaged over whole turns) and as the
occupations of the normal modes of the rotating-frame Hamiltonian
(:mod:`saddlectl.quantum.normal_modes`: slow transverse, fast transverse, axial). The design of
the first gain setting is stored in the dataset for ``saddlectl export-gains``.
"""

from __future__ import annotations

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field, PositiveFloat, model_validator
from scipy import constants as sc

from saddlectl.control.lqg import RotatingLqgController, design_lti_lqg
from saddlectl.frames import frame_transform
from saddlectl.physics.technical_noise import technical_noise
from saddlectl.quantum.normal_modes import MODE_NAMES, normal_modes
from saddlectl.simulator.core import simulate, to_rotating_frame
from saddlectl.stability.noise_response import NoiseLevels, closed_loop_response, white_levels
from saddlectl.studies.figures import Figures, new_figure
from saddlectl.studies.param_checks import (
    OmegaRatio,
    Plant,
    check_before,
    check_latency_against_omega,
    check_rate,
    check_rate_against_omega,
    check_steps,
)
from saddlectl.studies.registry import StudyKind, register

AXES = ("xp", "yp", "z")


class LqgParams(BaseModel):
    """Parameters of an ``lqg`` study."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    omega_ratio: OmegaRatio = Field(default=1.5, description="Omega / Omega_c")
    input_weights: tuple[PositiveFloat, ...] = Field(default=(100.0, 300.0, 1000.0), min_length=1,
                                             description="input-weight factors (larger = softer)")
    sample_rate_hz: float = Field(default=50e6, gt=0)
    dt_s: float = Field(default=5e-9, gt=0)
    duration_s: float = Field(default=0.5e-3, gt=0)
    feedback_on_s: float = Field(default=0.05e-3, ge=0)
    stationary_after_s: float = Field(default=0.35e-3, ge=0, description="averaging starts [s]")
    n_particles: int = Field(default=200, ge=1)
    plant: Plant = "full"
    save_every: int = Field(default=20, ge=1)
    delay_samples: int = Field(default=0, ge=0, description="loop latency [samples] the exported "
                               "firmware controller is designed for (export-gains --format c)")

    @model_validator(mode="after")
    def _windows(self):
        check_rate("sample_rate_hz", self.sample_rate_hz, "dt_s", self.dt_s)
        saved = self.dt_s * self.save_every
        check_steps("duration_s", self.duration_s, "dt_s * save_every", saved)
        check_before("feedback_on_s", self.feedback_on_s, "duration_s", self.duration_s)
        check_before("stationary_after_s", self.stationary_after_s, "duration_s", self.duration_s)
        check_before("feedback_on_s", self.feedback_on_s, "stationary_after_s",
                     self.stationary_after_s, strict=False)
        if self.duration_s - self.stationary_after_s < 2 * saved:
            raise ValueError(f"stationary_after_s: got {self.stationary_after_s:g} s, expected at "
                             f"least two saved samples (dt_s * save_every = {saved:g} s) before "
                             f"duration_s = {self.duration_s:g} s")
        return self


def check(params: LqgParams, setup_data: dict) -> None:
    """The loop's sample rate against the rotation of the setup (Omega_c)."""
    check_rate_against_omega("params.sample_rate_hz", params.sample_rate_hz, "omega_ratio",
                             params.omega_ratio, setup_data)
    check_latency_against_omega("params.delay_samples", params.delay_samples, params.sample_rate_hz,
                                "omega_ratio", params.omega_ratio, setup_data)


def _predicted_covariance(model, design, levels) -> np.ndarray:
    """Stationary rotating-frame plant covariance of the loop: with the setup's white technical
    noise (:func:`~saddlectl.stability.noise_response.closed_loop_response`), NaN for coloured noise
    (not predicted) or a loop the noise destabilises."""
    if levels is None:
        return np.full((6, 6), np.nan)
    if levels == NoiseLevels():
        return design.closed_loop_covariance()[:6, :6]
    return closed_loop_response(model, design, levels).plant_covariance


def compute(model, params: LqgParams, ctx) -> xr.Dataset:
    omega = params.omega_ratio * model.omega_c_closed_form()
    eq = model.equilibrium_state[:3]
    modes = normal_modes(model, omega)
    seeds = ctx.seed_sequence().spawn(len(params.input_weights))
    spectra = technical_noise(model.setup).spectra
    noise_levels = white_levels(spectra, bandwidth_hz=0.5 / params.dt_s) if spectra else NoiseLevels()
    predicted, simulated, traces, settle = [], [], [], []
    occ_pred, occ_sim, t_lab_pred, t_lab_sim = [], [], [], []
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
        late = whole_turns(ds["time"].values, params.stationary_after_s, omega)
        simulated.append(np.nanmean(rel[late] ** 2, axis=(0, 1)))
        cov = _predicted_covariance(model, design, noise_levels)  # rotating frame, about z_eq
        predicted.append(np.diag(cov)[:3])
        occ_pred.append(modes.occupations(cov))
        states = np.concatenate([rel[late], rot["velocity"].values[late]], axis=-1).reshape(-1, 6)
        states = states[np.all(np.isfinite(states), axis=1)]
        occ_sim.append(modes.occupations(states.T @ states / max(len(states), 1)))
        t_lab_pred.append(lab_kinetic_temperature(model, cov, omega))
        lab_v = ds["velocity"].values[late]
        t_lab_sim.append(model.mass_kg * np.nanmean(lab_v**2, axis=(0, 1)) / sc.k)
        energy = np.nansum(np.nanmean(rel**2, axis=1), axis=1)
        target = 1.1 * np.trace(cov[:3, :3])
        after = np.nonzero((ds["time"].values >= params.feedback_on_s) & (energy <= target))[0]
        settle.append(ds["time"].values[after[0]] - params.feedback_on_s if after.size else np.nan)
        traces.append(ds["position"].values[:, : min(3, params.n_particles)] - eq)
    time = ds["time"].values
    out = xr.Dataset(
        {
            "predicted_variance_m2": (("input_weight", "rot_axis"), np.array(predicted),
                                      {"units": "m^2", "long_name": "rotating-frame position variance"}),
            "simulated_variance_m2": (("input_weight", "rot_axis"), np.array(simulated),
                                      {"units": "m^2", "long_name": "rotating-frame position variance"}),
            "mode_occupation_predicted": (("input_weight", "mode"), np.array(occ_pred), {
                "units": "1", "long_name": "<b^dagger b> per normal mode of H' (linear design)"}),
            "mode_occupation_simulated": (("input_weight", "mode"), np.array(occ_sim), {
                "units": "1", "long_name": "<b^dagger b> per normal mode of H' (simulated ensemble)"}),
            "kinetic_temperature_K_lab_predicted": (("input_weight", "axis"), np.array(t_lab_pred), {
                "units": "K", "long_name": "m <v_i^2> / k_B, lab frame, averaged over a turn"}),
            "kinetic_temperature_K_lab_simulated": (("input_weight", "axis"), np.array(t_lab_sim), {
                "units": "K", "long_name": "m <v_i^2> / k_B, lab frame, whole turns of the ensemble"}),
            "mode_frequency_hz": (("mode",), modes.frequencies_hz, {"units": "Hz"}),
            "mode_krein_sign": (("mode",), modes.krein_signs, {"units": "1"}),
            "settling_time_s": (("input_weight",), np.array(settle), {"units": "s"}),
            "trace_position_m": (("input_weight", "time", "sample_particle", "axis"),
                                 np.array(traces), {"units": "m", "long_name": "lab x, y, z - eq"}),
        },
        coords={"input_weight": ("input_weight", np.asarray(params.input_weights), {"units": "1"}),
                "rot_axis": ("rot_axis", list(AXES), {"units": "1"}),
                "mode": ("mode", list(MODE_NAMES), {"units": "1"}),
                "time": ("time", time, {"units": "s"}),
                "sample_particle": ("sample_particle", np.arange(traces[0].shape[1]),
                                    {"units": "1"}),
                "axis": ("axis", ["x", "y", "z"], {"units": "1"})},
        attrs={"omega_rad_s": omega, "feedback_on_s": params.feedback_on_s,
               "sample_rate_hz": params.sample_rate_hz, "n_particles": params.n_particles,
               "plant": params.plant,
               "technical_noise": ("; ".join(f"{c}: {sp.description}" for c, sp in spectra.items())
                                   or "none"),
               "technical_noise_predicted": ("not predicted (coloured spectra)" if noise_levels is None
                                             else "white, exact (closed-loop generalised Lyapunov)"
                                             if spectra else "none")},
    )
    from saddlectl.control.design import as_gain_design
    from saddlectl.io.design_dataset import design_to_dataset

    stored = design_to_dataset(as_gain_design(designs[0], equilibrium_m=tuple(float(v) for v in eq),
                                              theta0_rad=0.0))
    return xr.merge([out, stored], combine_attrs="no_conflicts")


def whole_turns(times_s: np.ndarray, start_s: float, omega_rad_s: float) -> np.ndarray:
    """Mask of the saved times from ``start_s`` on, cut to a whole number of half-turns pi/Omega.

    The lab-frame statistics of the trapped state repeat with the pattern (period pi/Omega):
    averages over whole periods are the turn averages the linear prediction gives.
    """
    period = np.pi / abs(omega_rad_s)
    span = times_s[-1] - start_s
    end = start_s + period * np.floor(span / period + 1e-9) if span >= period else times_s[-1]
    return (times_s >= start_s) & (times_s <= end + 1e-12 * period)


def lab_kinetic_temperature(model, covariance: np.ndarray, omega_rad_s: float,
                            *, n_angles: int = 64) -> np.ndarray:
    """Lab-frame kinetic temperatures ``m <v_i^2> / k_B`` [K] (x, y, z), averaged over a turn.

    ``covariance`` is the stationary covariance of the rotating-frame state ``x' = (r', v')``;
    the lab state at angle theta is ``T(theta) x'`` (:func:`saddlectl.frames.frame_transform`).
    """
    thetas = np.linspace(0.0, np.pi, n_angles, endpoint=False)
    t = frame_transform(thetas, omega_rad_s)
    lab = t @ covariance @ np.swapaxes(t, 1, 2)
    return model.mass_kg * np.diagonal(lab, axis1=1, axis2=2)[:, 3:].mean(axis=0) / sc.k


def summarize(ds: xr.Dataset) -> dict:
    ratio = (ds["simulated_variance_m2"] / ds["predicted_variance_m2"]).values
    first = {"input_weight": 0}

    def per_axis(name):
        return dict(zip(("x", "y", "z"), ds[name].isel(first).values.tolist(), strict=True))

    return {
        "omega_rad_s": ds.attrs["omega_rad_s"],
        "technical_noise": ds.attrs.get("technical_noise", "none"),
        "technical_noise_predicted": ds.attrs.get("technical_noise_predicted", "none"),
        "input_weights": ds["input_weight"].values.tolist(),
        "variance_ratio_simulated_over_predicted": {
            f"{w:g}": dict(zip(AXES, r.tolist(), strict=True))
            for w, r in zip(ds["input_weight"].values, ratio, strict=True)},
        "max_relative_covariance_error": float(np.max(np.abs(ratio - 1))),
        "settling_time_s": ds["settling_time_s"].values.tolist(),
        "mode_names": list(MODE_NAMES),
        "mode_frequencies_hz": ds["mode_frequency_hz"].values.tolist(),
        "mode_krein_signs": [int(s) for s in ds["mode_krein_sign"].values],
        "mode_occupations_predicted": ds["mode_occupation_predicted"].isel(first).values.tolist(),
        "mode_occupations_simulated": ds["mode_occupation_simulated"].isel(first).values.tolist(),
        "kinetic_temperature_K_lab_predicted": per_axis("kinetic_temperature_K_lab_predicted"),
        "kinetic_temperature_K_lab_simulated": per_axis("kinetic_temperature_K_lab_simulated"),
        "mode_occupations_by_input_weight": {
            f"{w:g}": {"predicted": p.tolist(), "simulated": q.tolist()}
            for w, p, q in zip(ds["input_weight"].values, ds["mode_occupation_predicted"].values,
                               ds["mode_occupation_simulated"].values, strict=True)},
    }


def plot(ds: xr.Dataset) -> Figures:
    t_us = ds["time"] * 1e6
    traces, axes = new_figure(figsize=(7, 6), nrows=3, ncols=1, sharex=True)
    first = ds["trace_position_m"].isel(input_weight=0, sample_particle=0)
    for ax, name in zip(axes, ("x", "y", "z"), strict=True):
        ax.plot(t_us, first.sel(axis=name) * 1e9, lw=0.5)
        ax.axvline(ds.attrs["feedback_on_s"] * 1e6, color="C3", ls="--")
        ax.set_ylabel(rf"${name} - {name}_\mathrm{{eq}}$ [nm]")
    axes[-1].set_xlabel("time [µs]")
    axes[0].set_title("LQG feedback switched on at the dashed line (lab frame)")

    transverse, ax = new_figure(figsize=(4.5, 4.5))
    late = ds["time"] >= ds["time"].values[-1] * 0.7
    for w in ds["input_weight"].values:
        tr = ds["trace_position_m"].sel(input_weight=w, sample_particle=0).isel(time=late.values)
        ax.plot(tr.sel(axis="x") * 1e9, tr.sel(axis="y") * 1e9, lw=0.4, label=f"input weight {w:g}")
    ax.set_aspect("equal")
    ax.set_xlabel("$x$ [nm]")
    ax.set_ylabel("$y$ [nm]")
    ax.legend(fontsize=7)
    return {"fig9a_traces": traces, "fig9b_transverse": transverse}


register(StudyKind("lqg", "rotating-frame LQG cooling on the simulator (paper Fig. 9), with "
                   "stored gains", LqgParams, compute, summarize, plot, check=check))
