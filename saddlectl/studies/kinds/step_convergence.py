"""Study kind ``step_convergence``: is the simulator's step small enough for the paper's regimes?

For each rotation rate (by default one per regime of the paper's Fig. 5: the side lobe at
0.1 Omega_c, escape at 0.5 Omega_c, dynamic trapping at 1.6 Omega_c) the same ensemble is simulated
at a ladder of integrator steps (independent noise per step: the comparison is statistical), and
three observables are compared with the finest step:

* the survival fraction (sigma sqrt(p (1 - p) / n) per step);
* the mean escape time of the particles that escape, and of the survivors the time-averaged
  <r^2> = <x^2 + y^2> over the second half of the run (sigma from the spread over particles; the
  comparison with the finest step is paired, particle by particle: every step starts from the same
  initial states with the same seeds, so the difference has a much smaller sigma than either);
* for trapped ensembles, the frequency of the highest peak of the lab x PSD (Welch), against the
  finest step's (resolution: the Welch bin).

A step is *verified* when every observable agrees with the finest step's within the tolerance
(relative for <r^2> and the escape time, absolute for survival, one bin for the peak) and the
statistical sigma of that comparison is itself below the tolerance (else: inconclusive). The
summary gives, per regime, the largest verified step (``verified_dt_s``) and the step the study
recommends: the smallest of them over the regimes; and whether the simulator's ``dt_s="auto"``
step (:func:`~saddlectl.simulator.core.auto_step`) is within the verified one in every regime
(``auto_step_verified``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field, PositiveFloat, model_validator

from saddlectl.errors import ConfigError
from saddlectl.simulator.core import auto_step
from saddlectl.studies.executors import TaskFailure
from saddlectl.studies.figures import OMEGA_RATIO, Figures, new_figure
from saddlectl.studies.param_checks import OmegaRatio, Plant, check_steps
from saddlectl.studies.payloads import model_of, setup_json
from saddlectl.studies.registry import StudyKind, register
from saddlectl.verification.ensemble_runs import OBSERVABLES, step_point
from saddlectl.verification.ensembles import particle_mean

#: how the figure shows each observable: (factor from SI, panel title)
_SHOWN = {"survival": (1.0, "survival fraction"), "escape_time_s": (1e6, "escape time [µs]"),
          "r2_m2": (1e18, r"$\langle r^2\rangle$ [nm$^2$]"), "peak_hz": (1e-3, "$x$ PSD peak [kHz]")}


class StepParams(BaseModel):
    """Parameters of a ``step_convergence`` study."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    omega_ratios: tuple[OmegaRatio, ...] = Field(default=(0.1, 0.5, 1.6), min_length=1,
                                                    description="Omega / Omega_c, one per regime")
    dts_s: tuple[PositiveFloat, ...] = Field(default=(50e-9, 20e-9, 10e-9, 5e-9, 2.5e-9, 1.25e-9),
                                             min_length=2, description="integrator steps [s]")
    duration_s: float = Field(default=1e-3, gt=0)
    n_particles: int = Field(default=400, ge=2)
    plant: Plant = "full"
    tolerance: float = Field(default=0.02, gt=0, description="relative (absolute for survival)")
    save_every_s: float = Field(default=100e-9, gt=0, description="saved-state interval [s]")

    @model_validator(mode="after")
    def _grid(self):
        if len(set(self.dts_s)) != len(self.dts_s):
            raise ValueError(f"dts_s: got {list(self.dts_s)}, expected distinct steps")
        # 16 saved intervals: the second half (<r^2>, the PSD peak) keeps a run of samples
        check_steps("duration_s", self.duration_s, "save_every_s", self.save_every_s, steps=16)
        return self


def _check(params: StepParams, setup_data) -> None:
    for dt in params.dts_s:
        ratio = params.save_every_s / dt
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError(f"params.save_every_s: {params.save_every_s:g} s is not a multiple of "
                              f"the step {dt:g} s; expected a common multiple of every dts_s")


@dataclass(frozen=True)
class StepPoint:
    """Task payload of ``step_convergence``: one regime at one integrator step."""

    setup_json: str
    omega_rad_s: float
    dt_s: float
    duration_s: float
    n_particles: int
    plant: str
    save_every: int
    seed: int


def step_task(point: StepPoint) -> dict:
    """``value``, ``sigma`` (of :data:`OBSERVABLES`) and ``per_particle`` of one ensemble (a task)."""
    values, sigmas, per = step_point(model_of(point.setup_json), omega_rad_s=point.omega_rad_s,
                                     dt_s=point.dt_s, duration_s=point.duration_s,
                                     n_particles=point.n_particles, plant=point.plant,
                                     save_every=point.save_every, seed=point.seed)
    return {"value": values, "sigma": sigmas, "per_particle": per}


def compute(model, params: StepParams, ctx) -> xr.Dataset:
    omega_c = model.omega_c_closed_form()
    dts = np.sort(np.asarray(params.dts_s))[::-1]
    duration = params.duration_s
    shape = (len(params.omega_ratios), dts.size, len(OBSERVABLES))
    values, sigmas = np.full(shape, np.nan), np.full(shape, np.nan)
    per_particle = np.full((*shape[:2], 2, params.n_particles), np.nan)
    text = setup_json(model)
    tasks = {f"point/{i}/{j}": StepPoint(text, params.omega_ratios[i] * omega_c, float(dts[j]),
                                         duration, params.n_particles, params.plant,
                                         round(params.save_every_s / dts[j]), ctx.seed + i)
             for i in range(len(params.omega_ratios)) for j in range(dts.size)}
    for k, result in enumerate(ctx.map(step_task, tasks, desc="steps").values()):
        if not isinstance(result, TaskFailure):
            i, j = divmod(k, dts.size)
            values[i, j], sigmas[i, j] = result["value"], result["sigma"]
            per_particle[i, j] = result["per_particle"]
    dims = ("omega_ratio", "dt", "observable")
    return xr.Dataset(
        {"value": (dims, values, {"units": "1, s, m^2, Hz (by observable)",
                                  "long_name": "survival, escape time, <r^2>, x PSD peak"}),
         "sigma": (dims, sigmas, {"units": "1, s, m^2, Hz (by observable)",
                                  "long_name": "statistical sigma (the bin for the peak)"}),
         "per_particle": (("omega_ratio", "dt", "quantity", "particle"), per_particle, {
             "units": "s, m^2 (by quantity)",
             "long_name": "escape time (NaN: survived) and time-averaged r^2 (NaN: escaped)"})},
        coords={"omega_ratio": ("omega_ratio", np.asarray(params.omega_ratios), {"units": "1"}),
                "dt": ("dt", dts, {"units": "s"}),
                "observable": ("observable", list(OBSERVABLES), {"units": "1"}),
                "quantity": ("quantity", ["escape_time_s", "r2_m2"], {"units": "1"}),
                "particle": ("particle", np.arange(params.n_particles), {"units": "1"})},
        attrs={"omega_c_rad_s": omega_c, "tolerance": params.tolerance, "plant": params.plant,
               "duration_s": duration, "n_particles": params.n_particles,
               "auto_dt_s": [auto_step(model, r * omega_c, duration) for r in params.omega_ratios]},
    )


def _verdicts(ds: xr.Dataset) -> dict:
    """Per regime and step: ``verified``, ``failed`` or ``inconclusive`` against the finest step."""
    tol = float(ds.attrs["tolerance"])
    out = {}
    for ratio in ds["omega_ratio"].values:
        v = ds["value"].sel(omega_ratio=ratio).values
        s = ds["sigma"].sel(omega_ratio=ratio).values
        per = ds["per_particle"].sel(omega_ratio=ratio).values  # (dt, quantity, particle)
        ref, ref_s = v[-1], s[-1]
        rows = {}
        for j, dt in enumerate(ds["dt"].values[:-1]):
            verdict = "verified"
            for k, name in enumerate(OBSERVABLES):
                if not (np.isfinite(v[j, k]) and np.isfinite(ref[k])):
                    if np.isfinite(v[j, k]) != np.isfinite(ref[k]):
                        verdict = "failed"
                    continue
                scale = 1.0 if name == "survival" else abs(ref[k]) or 1.0
                diff = abs(v[j, k] - ref[k]) / scale
                sigma = math.hypot(s[j, k], ref_s[k]) / scale
                if name in ("escape_time_s", "r2_m2"):  # paired: the same particles at both steps
                    q = 0 if name == "escape_time_s" else 1
                    d = per[j, q] - per[-1, q]
                    d = d[np.isfinite(d)]
                    if d.size >= 2:
                        sigma = min(sigma, float(particle_mean(d).sigma) / scale)
                allowed = 1.5 * s[j, k] / scale if name == "peak_hz" else tol
                if diff > allowed + 2 * sigma:
                    verdict = "failed"
                elif name != "peak_hz" and sigma > tol and verdict == "verified":
                    verdict = "inconclusive"
            rows[float(dt)] = verdict
        out[float(ratio)] = rows
    return out


def summarize(ds: xr.Dataset) -> dict:
    verdicts = _verdicts(ds)
    finest = float(ds["dt"].values[-1])
    largest = {}
    for ratio, rows in verdicts.items():
        good = finest
        for dt in sorted(rows, reverse=False):  # from fine to coarse: stop at the first failure
            if rows[dt] != "verified":
                break
            good = dt
        largest[ratio] = good
    auto = dict(zip(largest, np.atleast_1d(ds.attrs["auto_dt_s"]).tolist(), strict=True))
    return {"omega_c_rad_s": ds.attrs["omega_c_rad_s"], "tolerance": ds.attrs["tolerance"],
            "finest_dt_s": finest, "verdicts": {str(r): {f"{dt:g}": v for dt, v in rows.items()}
                                                for r, rows in verdicts.items()},
            "verified_dt_s": {str(r): dt for r, dt in largest.items()},
            "recommended_dt_s": min(largest.values()),
            "auto_dt_s": {str(r): dt for r, dt in auto.items()},
            "auto_step_verified": bool(all(auto[r] <= largest[r] for r in largest))}


def plot(ds: xr.Dataset) -> Figures:
    fig, axes = new_figure(figsize=(16, 3.8), nrows=1, ncols=4)
    dts = ds["dt"].values * 1e9
    for k, name in enumerate(OBSERVABLES):
        ax = axes[k]
        factor, title = _SHOWN[name]
        for ratio in ds["omega_ratio"].values:
            v = ds["value"].sel(omega_ratio=ratio, observable=name).values
            s = ds["sigma"].sel(omega_ratio=ratio, observable=name).values
            if np.all(np.isnan(v)):
                continue
            ax.errorbar(dts, v * factor, yerr=s * factor, fmt="o-", label=f"{OMEGA_RATIO} = {ratio:g}")
        ax.set(xscale="log", xlabel=r"$\Delta t$ [ns]", title=title)
        ax.legend(fontsize=7)
    return {"step_convergence": fig}


register(StudyKind("step_convergence", "simulator step against accuracy in the paper's regimes "
                   "(survival, escape time, <r^2>, PSD peak vs dt)", StepParams, compute, summarize,
                   plot, check=_check))
