"""Study kind ``lqg_delay``: steady occupations against the loop latency, predicted and simulated.

At the design of the paper's Fig. 9 (``omega_ratio``, ``input_weight``), the periodic sampled LQG of
the lab-frame plant is designed for each latency of ``delay_samples``
(:func:`saddlectl.control.delay.delay_design`: the plant augmented with the d pending forces) and
run on the simulator with the same latency in its loop
(:func:`saddlectl.verification.designs.simulate_designs`), one task per latency through the
study's executor, all with the same seed (common random numbers). The periodic design needs a whole
number of samples per half-turn: ``sample_rate_hz`` is replaced by the nearest such rate (stored as
``sample_rate_hz`` in the attributes, the asked one as ``requested_sample_rate_hz``).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import xarray as xr
from pydantic import Field, PositiveFloat, model_validator

from saddlectl.control.delay import delay_design, max_delay_samples
from saddlectl.control.sampled import design_periodic_lqg
from saddlectl.errors import ConfigError
from saddlectl.linear.sampled import commensurate_period, commensurate_sample_rates
from saddlectl.quantum.normal_modes import MODE_NAMES, normal_modes
from saddlectl.studies.executors import TaskFailure
from saddlectl.studies.figures import Figures, new_figure
from saddlectl.studies.lqg_params import LqgLoopParams, check_loop
from saddlectl.studies.payloads import model_of, setup_json
from saddlectl.studies.registry import StudyKind, register
from saddlectl.verification.designs import simulate_designs

AXES = ("xp", "yp", "z")


class LqgDelayParams(LqgLoopParams):
    """Parameters of an ``lqg_delay`` study (the loop and its ensemble:
    :class:`~saddlectl.studies.lqg_params.LqgLoopParams`)."""

    sample_rate_hz: float = Field(default=50e6, gt=0, description="loop rate (nearest whole "
                                  "number of samples per half-turn is used)")
    duration_s: float = Field(default=0.3e-3, gt=0)
    n_particles: int = Field(default=50, ge=2)
    input_weight: PositiveFloat = Field(default=100.0, description="input-weight factor of R")
    delay_samples: tuple[int, ...] = Field(default=(0, 1, 2, 3, 4, 5, 6, 7, 8), min_length=1,
                                           description="loop latencies [samples]")
    steps_per_sample: int = Field(default=4, ge=1, description="integrator steps per sample")
    warmup_s: float = Field(default=0.05e-3, ge=0, description="discarded start [s]")

    @model_validator(mode="after")
    def _windows(self):
        if any(d < 0 for d in self.delay_samples):
            raise ValueError(f"delay_samples: got {list(self.delay_samples)}, expected integers >= 0")
        if self.warmup_s >= self.duration_s:
            raise ValueError(f"warmup_s: got {self.warmup_s:g} s, expected less than duration_s = "
                             f"{self.duration_s:g} s")
        return self


def _rate(omega: float, fs: float) -> float:
    return fs if commensurate_period(omega, fs) is not None else commensurate_sample_rates(omega, fs)[0]


def check(params: LqgDelayParams, setup_data: dict) -> None:
    """The sample rate against Omega_c, and every latency within a half-turn of samples."""
    check_loop(params, setup_data, longest_delay_samples=max(params.delay_samples))


@dataclass(frozen=True)
class LatencyRun:
    """Task payload of ``lqg_delay``: the design for one latency, run on the plant."""

    setup_json: str
    params: LqgDelayParams
    sample_rate_hz: float
    delay_samples: int
    seed: int


@functools.lru_cache(maxsize=4)
def _base_design(setup_json_text: str, params: LqgDelayParams, sample_rate_hz: float):
    """The delay-0 periodic LQG of Fig. 9's weights (computed once per worker process)."""
    model = model_of(setup_json_text)
    omega = params.omega_rad_s(model)
    r = params.input_weight * np.eye(3) / (model.mass_kg * omega**2)
    return design_periodic_lqg(model, omega, sample_rate_hz, R=r)


def latency_task(run: LatencyRun) -> dict:
    """Predicted and simulated occupations and energies of one latency (a task; every latency
    runs with the same seed: common random numbers)."""
    model, params, fs = model_of(run.setup_json), run.params, run.sample_rate_hz
    des = delay_design(_base_design(run.setup_json, params, fs), delay_samples=run.delay_samples)
    sim = simulate_designs(model, {"d": des}, n_particles=params.n_particles,
                           duration_s=math.ceil(params.duration_s * fs) / fs,
                           dt_s=1.0 / (fs * params.steps_per_sample), seed=run.seed,
                           plant=params.plant, warmup_s=params.warmup_s)["d"]
    return {"predicted": des.mode_occupations(model), "simulated": sim.simulated_mode_occupations,
            "energy_predicted": sim.predicted_energy_J, "energy_simulated": sim.simulated_energy_J,
            "energy_sigma": sim.simulated_energy_sigma_J, "survived": sim.survived}


def compute(model, params: LqgDelayParams, ctx) -> xr.Dataset:
    omega = params.omega_rad_s(model)
    fs = _rate(omega, params.sample_rate_hz)
    n_period = commensurate_period(omega, fs)
    longest = max(params.delay_samples)
    if longest > max_delay_samples(n_period):
        raise ConfigError(f"params.delay_samples: got {longest}, expected at most {n_period} (the "
                          f"samples of a half-turn pi/Omega at {fs:.9g} Hz)")
    seed = int(ctx.seed_sequence().generate_state(1)[0])
    text = setup_json(model)
    # a setup without a design or without normal modes fails here, before any task
    _base_design(text, params, fs)
    normal_modes(model, omega)
    tasks = {f"delay/{d}": LatencyRun(text, params, fs, int(d), seed) for d in params.delay_samples}
    runs = ctx.map(latency_task, tasks, desc="latencies")

    def stacked(key, shape):  # NaN for a latency whose task failed (its error is in task_status)
        return np.array([np.full(shape, np.nan) if isinstance(r, TaskFailure) else r[key]
                         for r in (runs[k] for k in tasks)], dtype=float)

    pred, sim = stacked("predicted", 3), stacked("simulated", 3)
    e_pred, e_sim, e_sig = (stacked(k, 3) for k in ("energy_predicted", "energy_simulated",
                                                   "energy_sigma"))
    survived = stacked("survived", ())
    return xr.Dataset(
        {
            "mode_occupation_predicted": (("delay", "mode"), np.array(pred), {
                "units": "1", "long_name": "<b^dagger b> per normal mode (closed-loop covariance)"}),
            "mode_occupation_simulated": (("delay", "mode"), np.array(sim), {
                "units": "1", "long_name": "<b^dagger b> per normal mode (simulated ensemble)"}),
            "energy_J_predicted": (("delay", "rot_axis"), np.array(e_pred), {"units": "J"}),
            "energy_J_simulated": (("delay", "rot_axis"), np.array(e_sim), {"units": "J"}),
            "energy_J_simulated_sigma": (("delay", "rot_axis"), np.array(e_sig), {
                "units": "J", "long_name": "1 sigma over particles of the time-averaged energy"}),
            "survived": (("delay",), survived, {"units": "1"}),
        },
        coords={"delay": ("delay", np.asarray(params.delay_samples), {"units": "samples"}),
                "mode": ("mode", list(MODE_NAMES), {"units": "1"}),
                "rot_axis": ("rot_axis", list(AXES), {"units": "1"})},
        attrs={"omega_rad_s": omega, "sample_rate_hz": fs,
               "requested_sample_rate_hz": params.sample_rate_hz, "period_samples": n_period,
               "n_particles": params.n_particles, "plant": params.plant})


def summarize(ds: xr.Dataset) -> dict:
    fs = ds.attrs["sample_rate_hz"]
    z = (ds["energy_J_simulated"] - ds["energy_J_predicted"]) / ds["energy_J_simulated_sigma"]
    return {
        "omega_rad_s": ds.attrs["omega_rad_s"], "sample_rate_hz": fs,
        "requested_sample_rate_hz": ds.attrs["requested_sample_rate_hz"],
        "delay_samples": ds["delay"].values.tolist(),
        "latency_s": (ds["delay"].values / fs).tolist(),
        "mode_names": list(MODE_NAMES),
        "mode_occupations_predicted": ds["mode_occupation_predicted"].values.tolist(),
        "mode_occupations_simulated": ds["mode_occupation_simulated"].values.tolist(),
        "max_energy_deviation_sigma": (float(np.nanmax(np.abs(z.values)))
                                       if np.isfinite(z.values).any() else None),
        "survived": ds["survived"].values.tolist(),
    }


def plot(ds: xr.Dataset) -> Figures:
    fig, ax = new_figure(figsize=(5.5, 4))
    delay = ds["delay"].values
    for j, name in enumerate(ds["mode"].values):
        ax.plot(delay, ds["mode_occupation_predicted"].values[:, j], "-", color=f"C{j}",
                label=f"{name} (predicted)")
        ax.plot(delay, ds["mode_occupation_simulated"].values[:, j], "o", color=f"C{j}",
                label=f"{name} (simulated)")
    ax.set_xlabel(f"loop latency [samples of {1e9 / ds.attrs['sample_rate_hz']:.3g} ns]")
    ax.set_ylabel("steady occupation")
    ax.set_yscale("log")
    ax.legend(fontsize=7)
    ax.set_title("LQG designed for the latency (Fig. 9 design)")
    return {"occupation_vs_delay": fig}


register(StudyKind("lqg_delay", "steady occupations against the loop latency, the LQG designed for "
                   "each delay, predicted and simulated", LqgDelayParams, compute, summarize, plot,
                   check=check))
