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

from dataclasses import dataclass, fields

import numpy as np
import xarray as xr
from pydantic import Field, PositiveFloat, model_validator

from saddlectl.control.lqg import design_lti_lqg
from saddlectl.errors import SolverError
from saddlectl.physics.technical_noise import technical_noise
from saddlectl.quantum.normal_modes import MODE_NAMES, normal_modes
from saddlectl.stability.noise_model import NoiseLevels, white_levels
from saddlectl.studies.executors import TaskFailure
from saddlectl.studies.figures import Figures, new_figure
from saddlectl.studies.lqg_params import LqgLoopParams, check_loop
from saddlectl.studies.param_checks import check_before, check_rate, check_steps
from saddlectl.studies.payloads import model_of, setup_json
from saddlectl.studies.registry import StudyKind, register
from saddlectl.verification.lti_lqg import check_lti_lqg

AXES = ("xp", "yp", "z")


class LqgParams(LqgLoopParams):
    """Parameters of an ``lqg`` study (the loop and its ensemble:
    :class:`~saddlectl.studies.lqg_params.LqgLoopParams`)."""

    input_weights: tuple[PositiveFloat, ...] = Field(default=(100.0, 300.0, 1000.0), min_length=1,
                                             description="input-weight factors (larger = softer)")
    dt_s: float = Field(default=5e-9, gt=0)
    feedback_on_s: float = Field(default=0.05e-3, ge=0)
    stationary_after_s: float = Field(default=0.35e-3, ge=0, description="averaging starts [s]")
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
    """The loop's sample rate and latency against the rotation of the setup (Omega_c)."""
    check_loop(params, setup_data, longest_delay_samples=params.delay_samples)


@dataclass(frozen=True)
class LqgPoint:
    """Task payload of ``lqg``: the design of one input weight checked on the plant."""

    setup_json: str
    params: LqgParams
    input_weight: float
    seed: int


def _noise_levels(model, params: LqgParams) -> NoiseLevels | None:
    """White technical-noise levels of the prediction (None for coloured spectra)."""
    spectra = technical_noise(model.setup).spectra
    return white_levels(spectra, bandwidth_hz=0.5 / params.dt_s) if spectra else NoiseLevels()


def lqg_task(point: LqgPoint) -> dict:
    """The :class:`~saddlectl.verification.lti_lqg.LtiLqgCheck` of one input weight, as arrays
    (a task)."""
    model, params = model_of(point.setup_json), point.params
    omega = params.omega_rad_s(model)
    result = check_lti_lqg(model, design_lti_lqg(model, omega, input_weight=point.input_weight),
                           omega_rad_s=omega, sample_rate_hz=params.sample_rate_hz,
                           feedback_on_s=params.feedback_on_s,
                           stationary_after_s=params.stationary_after_s,
                           duration_s=params.duration_s, dt_s=params.dt_s,
                           n_particles=params.n_particles, seed=point.seed, plant=params.plant,
                           save_every=params.save_every,
                           noise_levels=_noise_levels(model, params))
    return {f.name: getattr(result, f.name) for f in fields(result)}


def compute(model, params: LqgParams, ctx) -> xr.Dataset:
    omega = params.omega_rad_s(model)
    eq = model.equilibrium_state[:3]
    modes = normal_modes(model, omega)
    seeds = ctx.seed_sequence().spawn(len(params.input_weights))
    spectra = technical_noise(model.setup).spectra
    noise_levels = _noise_levels(model, params)
    text = setup_json(model)
    tasks = {f"weight/{j}": LqgPoint(text, params, float(w), int(seeds[j].generate_state(1)[0]))
             for j, w in enumerate(params.input_weights)}
    checks = [_raise_failure(r) for r in ctx.map(lqg_task, tasks, desc="LQG designs").values()]

    def stacked(name):
        return np.array([c[name] for c in checks])

    predicted, simulated = stacked("predicted_variance_m2"), stacked("simulated_variance_m2")
    occ_pred, occ_sim = stacked("predicted_occupations"), stacked("simulated_occupations")
    t_lab_pred = stacked("predicted_kinetic_temperature_K_lab")
    t_lab_sim = stacked("simulated_kinetic_temperature_K_lab")
    settle, traces = stacked("settling_time_s"), stacked("trace_position_m")
    time = checks[0]["time_s"]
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

    first = design_lti_lqg(model, omega, input_weight=params.input_weights[0])
    stored = design_to_dataset(as_gain_design(first, equilibrium_m=tuple(float(v) for v in eq),
                                              theta0_rad=0.0))
    return xr.merge([out, stored], combine_attrs="no_conflicts")


def _raise_failure(result):
    if isinstance(result, TaskFailure):
        raise SolverError(f"lqg: the check {result.key} failed ({result.message})")
    return result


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
