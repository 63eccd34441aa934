"""Study kind ``force_sensitivity``: force-noise ASD along lab x, y, z, free and with LQG feedback.

The spectra come from :mod:`saddlectl.quantum.force_sensitivity` (thermal, recoil, backaction and
imprecision referred to force through the lab-frame response ``H_0``, one-sided). They are checked
on the simulator by a weak force tone recovered by a lock-in on the measured position
(:mod:`saddlectl.verification.force_tone`, :mod:`saddlectl.verification.lockin`; F0 is set so that
one segment has the predicted power SNR ``tone_snr``), with feedback at the frequency of the
smallest total force ASD, without it ``free_detuning_hz`` below
(:func:`~saddlectl.verification.force_tone.check_frequency_hz`). Reported: measured/predicted
amplitude, noise variance and SNR, each with its 1-sigma statistical error.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Literal

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field

from saddlectl.control.lqg import design_lti_lqg
from saddlectl.errors import ConfigError
from saddlectl.quantum.force_sensitivity import (
    FORCE_NOISE_SOURCES,
    force_sensitivity,
    minimum_force_noise,
    standard_quantum_limit_N2_per_hz,
)
from saddlectl.studies.executors import TaskFailure
from saddlectl.studies.figures import Figures, new_figure
from saddlectl.studies.param_checks import OMEGA_RATIO_MAX, Plant
from saddlectl.studies.payloads import model_of, setup_json
from saddlectl.studies.registry import StudyKind, register
from saddlectl.verification.force_tone import (
    ToneCheckSettings,
    check_frequency_hz,
    plan_tone,
    run_tone_check,
    sample_period,
)
from saddlectl.verification.lockin import LockinCheck, lockin_statistics

AXES = ("x", "y", "z")
CASES = ("free", "feedback")
#: the statistics of each tone check: those of the lock-in, and the surviving fraction
CHECK_KEYS = (*(f.name for f in fields(LockinCheck)), "survival_fraction")


class ForceSensitivityParams(BaseModel):
    """Parameters of a ``force_sensitivity`` study."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    omega_ratio: float = Field(default=1.5, gt=1.0, le=OMEGA_RATIO_MAX, description="Omega / Omega_c")
    min_frequency_hz: float = Field(default=1e3, gt=0)
    max_frequency_hz: float = Field(default=2e6, gt=0)
    n_frequencies: int = Field(default=1500, ge=16, le=100000, description="log grid of the spectra")
    input_weight: float = Field(default=100.0, gt=0, description="LQG input-weight factor")
    check_axis: str = Field(default="x", pattern="^[xyz]$", description="axis of the force tone")
    check_cases: tuple[Literal["free", "feedback"], ...] = Field(default=CASES, min_length=1)
    check_plants: tuple[Plant, ...] = Field(default=("linear", "full"), min_length=1)
    tone_snr: float = Field(default=100.0, gt=0,
                            description="predicted power SNR of one segment (sets F0)")
    free_detuning_hz: float = Field(default=10e3, gt=0,
                                    description="free check: f0 below the free minimum [Hz]")
    n_particles: int = Field(default=32, ge=2)
    n_segments: int = Field(default=4, ge=1)
    segment_s: float = Field(default=1e-3, gt=0, description="lock-in segment [s]")
    discard_s: float = Field(default=0.1e-3, ge=0, description="before the first segment [s]")
    sample_rate_hz: float = Field(default=50e6, gt=0, description="controller and detector rate")
    dt_s: float = Field(default=10e-9, gt=0, description="integrator step [s]")


def _settings(params: ForceSensitivityParams) -> ToneCheckSettings:
    return ToneCheckSettings(**{f.name: getattr(params, f.name) for f in fields(ToneCheckSettings)})


def check(params: ForceSensitivityParams, setup_data) -> None:
    """What the schema cannot see: the grid, the names, the sampling of the check."""
    if params.max_frequency_hz <= params.min_frequency_hz:
        raise ConfigError(f"params.max_frequency_hz: got {params.max_frequency_hz:g} Hz, expected "
                          f"more than params.min_frequency_hz = {params.min_frequency_hz:g} Hz")
    for key, values in (("check_cases", params.check_cases), ("check_plants", params.check_plants)):
        if len(set(values)) != len(values):
            raise ConfigError(f"params.{key}: got {list(values)}, expected no repeats")
    free = params.free_detuning_hz if "free" in params.check_cases else None
    _settings(params).check_sampling(free_detuning_hz=free, prefix="params.")
    if setup_data.get("detection") is None:
        raise ConfigError("detection: the force-sensitivity study needs a detection section "
                          "(efficiency x, y, z)")


# ------------------------------------------------------------------------------ tasks
@dataclass(frozen=True)
class TonePoint:
    """Task payload of ``force_sensitivity``: the tone check of one case on one plant."""

    setup_json: str
    omega_rad_s: float
    input_weight: float
    case: str
    plant: str
    frequency_hz: float
    force_N: float
    settings: ToneCheckSettings
    seed: int


def tone_task(point: TonePoint) -> dict:
    """The lock-in outputs ``z`` [m] and the ``survived`` fraction of one check (a task)."""
    model = model_of(point.setup_json)
    design = (design_lti_lqg(model, point.omega_rad_s, input_weight=point.input_weight)
              if point.case == "feedback" else None)
    z, survived, _, _ = run_tone_check(model, point.omega_rad_s, design, point.case, point.plant,
                                       point.frequency_hz, point.force_N, point.settings,
                                       point.seed)
    return {"z": z, "survived": survived}


# ------------------------------------------------------------------------------ compute
def compute(model, params: ForceSensitivityParams, ctx) -> xr.Dataset:
    omega = params.omega_ratio * model.omega_c_closed_form()
    designs = {"free": None, "feedback": design_lti_lqg(model, omega,
                                                        input_weight=params.input_weight)}
    span = (params.min_frequency_hz, params.max_frequency_hz)
    freqs = np.geomspace(*span, params.n_frequencies)
    spectra, minima = {}, {}
    for case in ctx.progress(CASES, "force spectra"):
        spectra[case] = force_sensitivity(model, omega, freqs, design=designs[case])
        minima[case] = minimum_force_noise(model, omega, design=designs[case], frequency_range_hz=span)
    axis = AXES.index(params.check_axis)
    cases, plants = params.check_cases, params.check_plants
    stats = {key: np.full((len(cases), len(plants)), np.nan) for key in CHECK_KEYS}
    seeds = ctx.seed_sequence().spawn(len(cases) * len(plants))
    h, _ = sample_period(params.sample_rate_hz, params.dt_s)
    n_seg = round(params.segment_s / h)
    settings = _settings(params)
    plans = [plan_tone(model, omega, designs[case], axis=axis, snr=params.tone_snr, sample_dt_s=h,
                       n_samples=n_seg, frequency_hz=check_frequency_hz(
                           minima[case], axis=axis, case=case,
                           free_detuning_hz=params.free_detuning_hz)) for case in cases]
    tasks, expected = {}, {}
    for i, (case, plan) in enumerate(zip(cases, plans, strict=True)):
        for j, plant in enumerate(plants):
            tasks[f"{case}/{plant}"] = TonePoint(
                setup_json(model), omega, params.input_weight, case, plant, plan.frequency_hz,
                plan.force_N, settings, int(seeds[i * len(plants) + j].generate_state(1)[0]))
            expected[f"{case}/{plant}"] = (i, j, plan.expected_m, plan.noise_variance_m2)
    for key, result in ctx.map(tone_task, tasks, desc="tone checks").items():
        i, j, mean, variance = expected[key]
        if isinstance(result, TaskFailure):
            continue  # NaN statistics; the failure is in task_status
        found = lockin_statistics(result["z"], mean, variance)
        for f in fields(found):
            stats[f.name][i, j] = getattr(found, f.name)
        stats["survival_fraction"][i, j] = result["survived"]
    return _dataset(model, params, omega, freqs, spectra, minima, stats, plans, h, n_seg)


def _dataset(model, params, omega, freqs, spectra, minima, stats, plans, h, n_seg) -> xr.Dataset:
    def per_case(fn):
        return np.stack([fn(spectra[c]) for c in CASES])

    def per_check(fn):
        return np.array([fn(plan) for plan in plans])

    contrib = per_case(lambda s: np.sqrt(s.contributions_N2_per_hz))
    sources = spectra["free"].sources
    data = {
        "force_asd_N_per_sqrt_hz": (("case", "source", "frequency", "axis"), contrib, {
            "units": "N/sqrt(Hz)", "long_name": "one-sided force-referred noise ASD by source"}),
        "total_force_asd_N_per_sqrt_hz": (("case", "frequency", "axis"), per_case(
            lambda s: s.total_asd_N_per_sqrt_hz), {"units": "N/sqrt(Hz)",
                                                   "long_name": "one-sided total force noise"}),
        "response_magnitude_m_per_N": (("case", "frequency", "axis"), per_case(
            lambda s: np.abs(s.response_m_per_N)), {"units": "m/N",
                                                    "long_name": "|H_0,ii|, lab frame"}),
        "response_phase_rad": (("case", "frequency", "axis"), per_case(
            lambda s: np.angle(s.response_m_per_N)), {"units": "rad"}),
        "measured_position_psd_m2_per_hz": (("case", "frequency", "axis"), per_case(
            lambda s: s.measured_total_psd_m2_per_hz), {
            "units": "m^2/Hz", "long_name": "one-sided time-averaged PSD of the measured position"}),
        "sql_force_asd_N_per_sqrt_hz": (("case", "frequency", "axis"), per_case(
            lambda s: np.sqrt(standard_quantum_limit_N2_per_hz(s.response_m_per_N))), {
            "units": "N/sqrt(Hz)", "long_name": "standard quantum limit 2 hbar / |H_0|"}),
        "input_force_asd_N_per_sqrt_hz": (("source", "axis"), np.sqrt(np.stack([
            sources.thermal_N2_per_hz, sources.recoil_N2_per_hz, sources.backaction_N2_per_hz,
            np.zeros(3)])), {"units": "N/sqrt(Hz)", "long_name": "white input force ASD"}),
        "imprecision_asd_m_per_sqrt_hz": (("axis",), np.sqrt(sources.imprecision_m2_per_hz),
                                          {"units": "m/sqrt(Hz)"}),
        "detection_efficiency": (("axis",), sources.detection_efficiency, {"units": "1"}),
        "min_total_force_asd_N_per_sqrt_hz": (("case", "axis"), np.stack(
            [minima[c].total_asd_N_per_sqrt_hz for c in CASES]), {"units": "N/sqrt(Hz)"}),
        "frequency_at_min_hz": (("case", "axis"), np.stack([minima[c].frequency_hz
                                                            for c in CASES]), {"units": "Hz"}),
        "min_force_asd_by_source_N_per_sqrt_hz": (("case", "source", "axis"), np.sqrt(np.stack(
            [minima[c].contributions_N2_per_hz for c in CASES])), {"units": "N/sqrt(Hz)"}),
        "tone_frequency_hz": (("check_case",), per_check(lambda p: p.frequency_hz), {"units": "Hz"}),
        "tone_force_N": (("check_case",), per_check(lambda p: p.force_N), {"units": "N"}),
        "tone_response_m_per_N": (("check_case",), per_check(lambda p: abs(p.response_m_per_N)), {
            "units": "m/N", "long_name": "|H_0| at f0"}),
        "tone_force_asd_N_per_sqrt_hz": (("check_case",), per_check(
            lambda p: p.force_asd_N_per_sqrt_hz), {"units": "N/sqrt(Hz)",
                                                   "long_name": "predicted total force ASD at f0"}),
        "snr_predicted_flat": (("check_case",), per_check(lambda p: p.snr_flat), {
            "units": "1", "long_name": "F0^2 T / (2 S_F(f0) ENBW), one segment"}),
    }
    for key, value in stats.items():
        units = "rad" if key == "phase_error_rad" else "1"
        data[key] = (("check_case", "check_plant"), value, {"units": units})
    coords = {"case": list(CASES), "source": list(FORCE_NOISE_SOURCES), "frequency": freqs,
              "axis": list(AXES), "check_case": list(params.check_cases),
              "check_plant": list(params.check_plants)}
    return xr.Dataset(
        data, coords={k: (k, v, {"units": "Hz" if k == "frequency" else "1"})
                      for k, v in coords.items()},
        attrs={"omega_rad_s": omega, "omega_ratio": params.omega_ratio,
               "pressure_Pa": model.setup.gas.pressure, "check_axis": params.check_axis,
               "segment_s": n_seg * h, "sample_dt_s": h, "n_segments": params.n_segments,
               "n_particles": params.n_particles, "input_weight": params.input_weight,
               "mass_kg": model.mass_kg, "damping_rate_per_s": model.damping_rate_per_s})


def summarize(ds: xr.Dataset) -> dict:
    def by_axis(values):
        return {a: float(v) for a, v in zip(AXES, np.asarray(values), strict=True)}

    thermal = ds["input_force_asd_N_per_sqrt_hz"].sel(source="thermal").values
    checks = {}
    for case in ds["check_case"].values:
        for plant in ds["check_plant"].values:
            sel = {"check_case": case, "check_plant": plant}
            checks[f"{case}/{plant}"] = {
                "tone_frequency_hz": float(ds["tone_frequency_hz"].sel(check_case=case)),
                "tone_force_N": float(ds["tone_force_N"].sel(check_case=case)),
                **{key: float(ds[key].sel(sel)) for key in (
                    "amplitude_ratio", "amplitude_ratio_sigma", "phase_error_rad", "noise_ratio",
                    "noise_ratio_sigma", "snr_predicted", "snr_measured", "snr_ratio",
                    "snr_ratio_sigma", "survival_fraction")},
                "snr_predicted_flat": float(ds["snr_predicted_flat"].sel(check_case=case))}
    return {
        "omega_rad_s": ds.attrs["omega_rad_s"],
        "thermal_force_asd_N_per_sqrt_hz": by_axis(thermal),
        # per lab axis: the trapped particle without feedback; both cases in the *_by_case keys
        "min_total_force_asd_N_per_sqrt_hz": by_axis(
            ds["min_total_force_asd_N_per_sqrt_hz"].sel(case="free").values),
        "frequency_at_min_hz": by_axis(ds["frequency_at_min_hz"].sel(case="free").values),
        "min_total_force_asd_N_per_sqrt_hz_by_case": {
            c: by_axis(ds["min_total_force_asd_N_per_sqrt_hz"].sel(case=c).values) for c in CASES},
        "frequency_at_min_hz_by_case": {c: by_axis(ds["frequency_at_min_hz"].sel(case=c).values)
                                        for c in CASES},
        "min_force_asd_by_source_N_per_sqrt_hz": {
            c: {src: by_axis(ds["min_force_asd_by_source_N_per_sqrt_hz"].sel(case=c, source=src))
                for src in ds["source"].values} for c in CASES},
        "injection_check": checks,
    }


def plot(ds: xr.Dataset) -> Figures:
    fig, axes = new_figure(figsize=(13, 7), nrows=2, ncols=3, sharex=True, sharey=True)
    f_khz = ds["frequency"].values / 1e3
    styles = {"thermal": "C0", "recoil": "C1", "backaction": "C2", "imprecision": "C3"}
    inputs = ds["input_force_asd_N_per_sqrt_hz"].values
    low = 0.3 * float(np.min(inputs[inputs > 0]))
    high = 1e4 * float(ds["min_total_force_asd_N_per_sqrt_hz"].max())
    for row, case in enumerate(CASES):
        for col, axis in enumerate(AXES):
            ax = axes[row, col]
            ax.loglog(f_khz, ds["total_force_asd_N_per_sqrt_hz"].sel(case=case, axis=axis),
                      "k", lw=2.0, alpha=0.5, label="total")
            for source, color in styles.items():
                ax.loglog(f_khz, ds["force_asd_N_per_sqrt_hz"].sel(case=case, source=source,
                                                                   axis=axis),
                          color=color, lw=0.8, ls="--", label=source)
            ax.loglog(f_khz, ds["sql_force_asd_N_per_sqrt_hz"].sel(case=case, axis=axis),
                      color="0.6", lw=0.8, ls=":", label=r"SQL $2\hbar/|H_0|$")
            ax.plot(ds["frequency_at_min_hz"].sel(case=case, axis=axis) / 1e3,
                    ds["min_total_force_asd_N_per_sqrt_hz"].sel(case=case, axis=axis), "kv",
                    ms=6, label="minimum")
            if axis == ds.attrs["check_axis"] and case in ds["check_case"].values:
                sel = ds.sel(check_case=case)
                for plant, marker in zip(ds["check_plant"].values, "os", strict=False):
                    # measured force noise at f0: S_F x (measured / predicted noise) / amplitude^2
                    asd = float(sel["tone_force_asd_N_per_sqrt_hz"])
                    ratio = float(sel["noise_ratio"].sel(check_plant=plant)) / float(
                        sel["amplitude_ratio"].sel(check_plant=plant)) ** 2
                    ax.plot(float(sel["tone_frequency_hz"]) / 1e3, asd * np.sqrt(ratio), marker,
                            mfc="none", color="m", ms=8, label=f"tone check ({plant})")
            ax.set_title(f"{case}, lab ${axis}$")
            ax.set_ylim(low, high)
            if col == 0:
                ax.set_ylabel(r"force ASD [N/$\sqrt{\mathrm{Hz}}$]")
            if row == 1:
                ax.set_xlabel("frequency [kHz]")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    return {"force_sensitivity": fig}


register(StudyKind("force_sensitivity", "one-sided force-noise ASD along lab x, y, z (thermal, "
                   "recoil, backaction, imprecision), free and with LQG feedback, checked by a "
                   "force tone on the simulator", ForceSensitivityParams, compute, summarize, plot,
                   check=check))
