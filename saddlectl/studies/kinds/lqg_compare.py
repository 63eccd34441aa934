"""Study kind ``lqg_compare``: sampled periodic LQG against the best LTI design on the simulator.

With lab-frame detection whose noise differs between x and y, the rotating-frame problem is
periodic; :func:`saddlectl.control.sampled.design_periodic_lqg` solves it exactly with N gain pairs
per half-turn, :func:`saddlectl.control.sampled.best_lti_lqg` is the best time-invariant design.
Both run on the simulator with common random numbers; the periodic design is stored for
``saddlectl export-gains``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field, model_validator
from scipy import constants as sc

from saddlectl.control import sampled
from saddlectl.errors import SolverError
from saddlectl.quantum.normal_modes import MODE_NAMES
from saddlectl.studies.executors import TaskFailure
from saddlectl.studies.figures import Figures, new_figure
from saddlectl.studies.param_checks import Plant, check_rate, check_steps
from saddlectl.studies.payloads import model_of, setup_json
from saddlectl.studies.registry import StudyKind, register
from saddlectl.verification.designs import simulate_designs
from saddlectl.verification.ensembles import particle_mean

AXES = ("xp", "yp", "z")
DESIGNS = ("periodic", "best_lti")


class CompareParams(BaseModel):
    """Parameters of an ``lqg_compare`` study."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    sample_rate_hz: float = Field(default=10e6, gt=0)
    samples_per_half_turn: int = Field(default=12, ge=2, description="N: Omega = pi fs / N")
    n_particles: int = Field(default=200, ge=2)
    duration_s: float = Field(default=300e-6, gt=0)
    dt_s: float = Field(default=10e-9, gt=0)
    plant: Plant = "full"

    @model_validator(mode="after")
    def _rates(self):
        check_rate("sample_rate_hz", self.sample_rate_hz, "dt_s", self.dt_s)
        # the periodic design has the period pi / Omega = samples_per_half_turn / sample_rate_hz
        check_steps("duration_s", self.duration_s, "the half-turn samples_per_half_turn / "
                    "sample_rate_hz", self.samples_per_half_turn / self.sample_rate_hz)
        return self


@dataclass(frozen=True)
class CompareRun:
    """Task payload of ``lqg_compare``: one design (``periodic`` or ``best_lti``) on the plant."""

    setup_json: str
    params: CompareParams
    design: str
    seed: int


def _design(model, params: CompareParams, name: str):
    omega = math.pi * params.sample_rate_hz / params.samples_per_half_turn
    build = sampled.design_periodic_lqg if name == "periodic" else sampled.best_lti_lqg
    return build(model, omega, params.sample_rate_hz)


def compare_task(run: CompareRun) -> dict:
    """The :class:`~saddlectl.verification.designs.DesignSimulation` of one design, as arrays
    (a task; every design runs with the same seed: common random numbers)."""
    model, params = model_of(run.setup_json), run.params
    result = simulate_designs(model, {run.design: _design(model, params, run.design)},
                              n_particles=params.n_particles, duration_s=params.duration_s,
                              dt_s=params.dt_s, seed=run.seed, plant=params.plant)[run.design]
    return {f.name: getattr(result, f.name) for f in fields(result)}


def compute(model, params: CompareParams, ctx) -> xr.Dataset:
    omega = math.pi * params.sample_rate_hz / params.samples_per_half_turn
    text = setup_json(model)
    tasks = {f"design/{d}": CompareRun(text, params, d, ctx.seed) for d in DESIGNS}
    res = {}
    for d, r in zip(DESIGNS, ctx.map(compare_task, tasks, desc="designs on the plant").values(),
                    strict=True):
        if isinstance(r, TaskFailure):
            raise SolverError(f"lqg_compare: the run {r.key} failed ({r.message})")
        res[d] = r

    def table(key):
        return np.array([np.asarray(res[d][key], float) for d in DESIGNS])

    diff = (res["best_lti"]["per_particle_energy_J"][:, :2].sum(1)
            - res["periodic"]["per_particle_energy_J"][:, :2].sum(1))
    paired = particle_mean(diff)
    out = xr.Dataset(
        {"predicted_energy_J": (("design", "rot_axis"), table("predicted_energy_J"), {
            "units": "J", "long_name": "rotating-frame energy per axis (the LQG cost's weights)"}),
         "simulated_energy_J": (("design", "rot_axis"), table("simulated_energy_J"), {"units": "J"}),
         "simulated_energy_sigma_J": (("design", "rot_axis"), table("simulated_energy_sigma_J"),
                                      {"units": "J"}),
         "predicted_mode_occupation": (("design", "mode"), table("predicted_mode_occupations"),
                                       {"units": "1", "long_name": "<b^dagger b> per normal mode"}),
         "simulated_mode_occupation": (("design", "mode"), table("simulated_mode_occupations"),
                                       {"units": "1", "long_name": "<b^dagger b> per normal mode"}),
         "predicted_kinetic_temperature_K_lab": (("design", "axis"),
                                                 table("predicted_kinetic_temperature_K_lab"),
                                                 {"units": "K", "long_name": "m <v_i^2> / k_B, lab"}),
         "simulated_kinetic_temperature_K_lab": (("design", "axis"),
                                                 table("simulated_kinetic_temperature_K_lab"),
                                                 {"units": "K", "long_name": "m <v_i^2> / k_B, lab"})},
        coords={"design": ("design", list(DESIGNS), {"units": "1"}),
                "rot_axis": ("rot_axis", list(AXES), {"units": "1"}),
                "mode": ("mode", list(MODE_NAMES), {"units": "1"}),
                "axis": ("axis", ["x", "y", "z"], {"units": "1"})},
        attrs={"omega_rad_s": omega, "omega_ratio": omega / model.omega_c_closed_form(),
               "sample_rate_hz": params.sample_rate_hz,
               "samples_per_half_turn": params.samples_per_half_turn,
               "paired_difference_sigma": float(paired.mean / paired.sigma),
               "plant": params.plant},
    )
    from saddlectl.control.design import as_gain_design
    from saddlectl.io.design_dataset import design_to_dataset

    stored = design_to_dataset(as_gain_design(_design(model, params, "periodic")))
    return xr.merge([out, stored], combine_attrs="no_conflicts")


def summarize(ds: xr.Dataset) -> dict:
    def transverse(name, design):
        return float(ds[name].sel(design=design, rot_axis=["xp", "yp"]).sum())

    return {
        "omega_rad_s": ds.attrs["omega_rad_s"], "omega_ratio": ds.attrs["omega_ratio"],
        "transverse_energy_ratio_lti_over_periodic": {
            "predicted": transverse("predicted_energy_J", "best_lti")
            / transverse("predicted_energy_J", "periodic"),
            "simulated": transverse("simulated_energy_J", "best_lti")
            / transverse("simulated_energy_J", "periodic")},
        "paired_difference_sigma": ds.attrs["paired_difference_sigma"],
        "mode_names": list(MODE_NAMES),
        "mode_occupations": {d: {
            "predicted": ds["predicted_mode_occupation"].sel(design=d).values.tolist(),
            "simulated": ds["simulated_mode_occupation"].sel(design=d).values.tolist()}
            for d in DESIGNS},
        "kinetic_temperature_K_lab": {d: {
            "predicted": dict(zip("xyz", ds["predicted_kinetic_temperature_K_lab"].sel(design=d)
                                  .values.tolist(), strict=True)),
            "simulated": dict(zip("xyz", ds["simulated_kinetic_temperature_K_lab"].sel(design=d)
                                  .values.tolist(), strict=True))}
            for d in DESIGNS},
    }


def plot(ds: xr.Dataset) -> Figures:
    fig, ax = new_figure(figsize=(6, 3.8))
    x = np.arange(len(AXES))
    for i, design in enumerate(DESIGNS):
        ax.bar(x + 0.4 * i - 0.2, ds["simulated_energy_J"].sel(design=design) / sc.k * 1e3, 0.38,
               yerr=ds["simulated_energy_sigma_J"].sel(design=design) / sc.k * 1e3,
               label=f"{design} (simulated)")
        ax.plot(x + 0.4 * i - 0.2, ds["predicted_energy_J"].sel(design=design) / sc.k * 1e3, "k_",
                ms=20, label="predicted" if i == 0 else None)
    ax.set_xticks(x, ["$x'$", "$y'$", "$z$"])
    ax.set_ylabel("energy / $k_B$ [mK]")
    ax.legend(fontsize=8)
    return {"lqg_periodic_vs_lti": fig}


register(StudyKind("lqg_compare", "sampled periodic LQG against the best LTI design on the "
                   "simulator", CompareParams, compute, summarize, plot))
