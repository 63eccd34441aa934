"""Study kind ``recovery``: bring the particle back after a state expansion and cool it again.

One cycle on the nonlinear simulator: the feedback-cooled particle is expanded by the optimal
switching protocol (rotation stopped at T), the rotation spun up at the slew limit to a peak rate,
brought to omega0 and held; once Omega has settled the feedback starts (a recapture LQG design for
a while, then the initial state's design, :class:`~saddlectl.control.lqg.ScheduledLqgController`).

**Recaptured**: alive and inside the linear region (|r_perp| < f l_peak, f the objective's
``linear_fraction``) at the end of the cooling window; the capture radius R_cap of the free trap is
measured by a capture scan (:func:`~saddlectl.verification.recovery.capture_scan`) and the ensemble's
spin-up excursions are reported against it. The prediction (spin-up pass below R_cap times the
closed-loop P(inside) at the end) and its lower bound ``linear_region_bound`` are those of
:mod:`saddlectl.protocols.recovery`. **Re-cooled**: every normal-mode occupation within
``recool_tolerance`` of the initial one (:func:`~saddlectl.verification.recovery.assess_recovery`).
**Optimised**: every candidate (peak x recapture input weight x filter noise factor x stage length)
is predicted through the executor; among those within ``recapture_tolerance`` of the best predicted
recapture the shortest predicted cycle wins (:func:`~saddlectl.protocols.recovery.choose_candidate`).
The **naive** recovery jumps back to omega0 with the initial design. ``cycle_time_s`` = settle +
time to recool (the repetition period).
"""

from __future__ import annotations

import functools
import math
from dataclasses import astuple

import numpy as np
import xarray as xr
from pydantic import Field, model_validator

from saddlectl.errors import ConfigError
from saddlectl.io.waveforms import write_waveform
from saddlectl.protocols.gaussian import peak_separation_m
from saddlectl.protocols.recovery import (
    CandidateSpec,
    RecoveryCandidate,
    choose_candidate,
    predict_candidate,
    recovery_search,
)
from saddlectl.quantum.gaussian_states import GaussianState
from saddlectl.quantum.normal_modes import MODE_NAMES, normal_modes
from saddlectl.studies.expansion_setup import ExpansionParams, map_checked, setup_problem
from saddlectl.studies.expansion_tasks import optimal_switchings
from saddlectl.studies.figures import OMEGA_RATIO, Figures, math_label, new_figure
from saddlectl.studies.param_checks import (
    OmegaRatio,
    check_levels,
    check_rate,
    check_rate_against_omega,
    check_samples,
)
from saddlectl.studies.registry import StudyKind, register
from saddlectl.studies.summaries import summary_entries
from saddlectl.verification.recovery import (
    CaptureScan,
    RecoveryRun,
    capture_radius,
    capture_scan,
    compare_recovery,
    recovery_variables,
    simulate_recovery,
)

RECOVERIES = ("optimised", "naive")
#: candidate predictions per task of ``ctx.map`` (each a short closed-loop propagation)
CANDIDATE_CHUNK = 16
#: radii of the stored excursion distributions, in units of the capture radius
_EXCURSION_GRID = np.linspace(0.0, 1.2, 121)
#: quantiles of the largest excursion reported per recovery
_QUANTILES = (0.5, 0.9, 0.99, 1.0)


class RecoveryParams(ExpansionParams):
    """Parameters of ``recovery``: the expansion (as the expansion kinds) and the recovery."""

    levels_omega_ratio: list[float] = Field(default=[1.5, 1.05, 0.0],
                                            description="levels of the expansion's switching protocol")
    grid_points: int = Field(default=12, ge=2)
    starts: int = Field(default=4, ge=1, description="starts of the expansion's switching-time search")
    max_iter: int = Field(default=200, ge=1)
    peak_omega_ratios: list[OmegaRatio] = Field(
        default=[1.5, 1.75, 2.0], min_length=1,
        description="peak Omega / Omega_c of the spin-up candidates (omega0_ratio is the naive one)")
    recapture_input_weights: list[float] = Field(
        default=[0.1], min_length=1, description="input weights of the recapture design's candidates")
    recapture_filter_noise_factors: list[float] = Field(
        default=[1.0], min_length=1,
        description="filter noise factors of the recapture design's candidates (1: optimal filter)")
    switch_after_s: list[float] = Field(
        default=[10e-6], min_length=1,
        description="candidate durations [s] of the recapture design before the initial one")
    recapture_tolerance: float = Field(default=1e-3, ge=0, lt=1,
                                       description="eligible: predicted recapture >= best - this")
    sample_rate_hz: float = Field(default=10e6, gt=0, description="LQG sample rate")
    cooling_s: float = Field(default=60e-6, gt=0, description="feedback window after Omega settles")
    recool_tolerance: float = Field(default=0.1, gt=0, description="re-cooled: occupations <= (1 + tol) n0")
    n_predicted: int = Field(default=200, ge=2, description="times of the predicted spin-up")
    prediction_step_s: float = Field(default=0.25e-6, gt=0, description="step of the predicted cooling")
    capture_scan_radii_m: list[float] = Field(
        default=[1.0e-7, 1.2e-7, 1.4e-7, 1.6e-7, 1.8e-7, 2.0e-7], min_length=2,
        description="start radii [m] of the capture scan (at rest in the rotating frame)")
    capture_scan_directions: int = Field(default=24, ge=1)
    capture_window_s: float = Field(default=3e-6, gt=0, description="excursion window of the scan")
    capture_scan_duration_s: float = Field(default=20e-6, gt=0, description="survival window of the scan")

    @model_validator(mode="after")
    def _recovery(self):
        check_levels("levels_omega_ratio", self.levels_omega_ratio, self.omega0_ratio,
                     self.omega_max_ratio)
        check_rate("sample_rate_hz", self.sample_rate_hz, "dt_s", self.dt_s)
        check_samples("cooling_s", self.cooling_s, "sample_rate_hz", self.sample_rate_hz)
        return self


def _check_params(params: RecoveryParams, setup_data: dict) -> None:
    for i, r in enumerate(params.peak_omega_ratios):
        if not params.omega0_ratio <= r <= params.omega_max_ratio:
            raise ConfigError(f"params.peak_omega_ratios.{i}: got {r!r}, expected within "
                              f"[omega0_ratio = {params.omega0_ratio}, omega_max_ratio = "
                              f"{params.omega_max_ratio}]")
    for key in ("recapture_input_weights", "recapture_filter_noise_factors", "switch_after_s",
                "capture_scan_radii_m"):
        for i, v in enumerate(getattr(params, key)):
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"params.{key}.{i}: got {v!r}, expected a finite number > 0")
    if params.capture_window_s > params.capture_scan_duration_s:
        raise ConfigError(f"params.capture_window_s: got {params.capture_window_s!r}, expected at most "
                          f"capture_scan_duration_s = {params.capture_scan_duration_s!r}")
    if params.duration_s * params.sample_rate_hz < 1:
        raise ConfigError(f"params.sample_rate_hz: got {params.sample_rate_hz!r}, expected at least "
                          "one sample per expansion")
    check_rate_against_omega("params.sample_rate_hz", params.sample_rate_hz, "omega_max_ratio",
                             params.omega_max_ratio, setup_data)


def _candidate_task(spec: CandidateSpec) -> list[float]:
    """The fields of one predicted candidate (a task of ``ctx.map``)."""
    return list(astuple(predict_candidate(spec)))


def compute(model, params: RecoveryParams, ctx) -> xr.Dataset:
    """Expansion, capture scan, every candidate predicted, both recoveries on the simulator."""
    lgm, setup, oc = setup_problem(model, params)
    w0 = setup.omega0_rad_s
    expansion = optimal_switchings(model, params, ctx, {"expansion": params.levels_omega_ratio},
                                   grid_points=params.grid_points, starts=params.starts,
                                   max_iter=params.max_iter)["expansion"][0].protocol
    radius = params.objective.linear_fraction * peak_separation_m(model)
    scan = map_checked(ctx, capture_scan, {"capture_scan": CaptureScan(
        model, w0, tuple(params.capture_scan_radii_m), params.capture_scan_directions,
        params.capture_window_s, params.capture_scan_duration_s, params.dt_s, params.plant, ctx.seed)},
        "capture scan")["capture_scan"]
    r_cap, largest_survivor = capture_radius(scan)
    if math.isnan(r_cap):
        raise ConfigError(f"params.capture_scan_radii_m: got {params.capture_scan_radii_m!r}, expected "
                          "radii reaching beyond the capture region (no scanned particle was lost)")
    modes = normal_modes(model, w0)
    n0 = GaussianState.from_lab(setup.covariance0, theta_rad=params.theta0_rad, omega_rad_s=w0,
                                mass_kg=lgm.mass_kg).occupations(modes)
    allowed = (1 + params.recool_tolerance) * n0
    pred_times = np.arange(0.0, params.cooling_s + 0.5 * params.prediction_step_s, params.prediction_step_s)
    search = recovery_search(
        lgm, expansion, setup.covariance0, start_s=setup.duration_s, omega_c_rad_s=oc, omega0_rad_s=w0,
        naive_omega_ratio=params.omega0_ratio, peak_omega_ratios=params.peak_omega_ratios,
        nominal_input_weight=params.initial.input_weight, input_weights=params.recapture_input_weights,
        filter_noise_factors=params.recapture_filter_noise_factors, switch_after_s=params.switch_after_s,
        cooling_s=params.cooling_s, radius_m=radius, capture_radius_m=r_cap,
        n_predicted=params.n_predicted, modes=modes, allowed=allowed, times_s=pred_times)
    candidates = [RecoveryCandidate(*values) for values in map_checked(
        ctx, _candidate_task, {f"candidate/{i}": spec for i, spec in enumerate(search.specs)},
        "recovery candidates", chunk_size=CANDIDATE_CHUNK).values()]
    best = choose_candidate(candidates, params.recapture_tolerance)
    plans = search.plans(best)
    n = params.n_particles
    runs = {f"recovery/{name}": RecoveryRun(
        lgm, plan.spin.protocol, plan.spin.settle_s, plan.stages, setup.covariance0, w0, setup.duration_s,
        modes, radius, n, ctx.seed, params.dt_s, params.plant, params.n_snapshots, params.sample_rate_hz)
        for name, plan in plans.items()}
    simulated = map_checked(ctx, simulate_recovery, runs, "recoveries")
    comparisons = [compare_recovery(
        simulated[f"recovery/{name}"], plan.spin, list(plan.stages), modes=modes, allowed=allowed,
        times_s=pred_times, radius_m=radius, capture_radius_m=r_cap,
        excursion_radii_m=_EXCURSION_GRID * r_cap, quantiles=_QUANTILES, n_particles=n,
        energy_scale_J=model.mass_kg * w0**2) for name, plan in plans.items()]
    for name, plan in plans.items():
        for fmt in ("csv", "npz"):
            ctx.export(f"waveform_{name}.{fmt}", functools.partial(
                write_waveform, plan.spin.protocol, sample_rate_hz=params.waveform_sample_rate_hz))
    fields = list(best.as_dict())
    data = {"scan_start_radius": (("scan",), scan["start_radius_m"], {"units": "m"}),
            "scan_excursion": (("scan",), scan["excursion_m"], {"units": "m"}),
            "scan_survived": (("scan",), np.asarray(scan["survived"], float), {"units": "1"}),
            "excursion_radius": (("excursion_radius",), _EXCURSION_GRID * r_cap, {"units": "m"}),
            "candidate_value": (("candidate", "candidate_field"), np.array(
                [[c.as_dict()[k] for k in fields] for c in candidates], float),
                {"units": "see candidate_units", "long_name": "every candidate recovery, predicted"}),
            **recovery_variables(comparisons)}
    ds_out = xr.Dataset(data, coords={
        "mode": ("mode", list(MODE_NAMES), {"units": "1"}),
        "recovery": ("recovery", list(plans), {"units": "1"}),
        "quantile": ("quantile", list(_QUANTILES), {"units": "1"}),
        "candidate_field": ("candidate_field", fields, {"units": "1"}),
        "candidate_units": ("candidate_field", ["s" if k.endswith("_s") else "1" for k in fields],
                            {"units": "1"})})
    for v in ds_out.coords:
        ds_out[v].attrs.setdefault("units", "1")
    ds_out.attrs = {"omega_c_rad_s": oc, "initial_occupations": n0.tolist(),
                    "expansion_duration_s": setup.duration_s, "n_particles": n,
                    "linear_radius_m": radius, "capture_radius_m": r_cap,
                    "scan_largest_survivor_excursion_m": largest_survivor,
                    "recapture_tolerance": params.recapture_tolerance,
                    "chosen_candidate": next(i for i, c in enumerate(candidates) if c is best)}
    return ds_out


_PER_RECOVERY = ("label", "recapture_fraction", "recapture_sigma", "recapture_lower_95",
                 "predicted_recapture", "predicted_spin_up_pass", "predicted_inside_at_end",
                 "linear_region_bound", "simulated_outside_linear_fraction",
                 "simulated_beyond_capture_fraction", "max_excursion_quantiles_m", "time_to_recool_s",
                 "predicted_time_to_recool_s", "recool_time_ratio", "cycle_time_s",
                 "predicted_cycle_time_s", "settle_time_s", "final_occupations", "stages")


def summarize(ds: xr.Dataset) -> dict:
    """The optimised recovery at top level, both below, with the naive one's figures."""
    at = ds.attrs
    per = {name: summary_entries(ds.sel(recovery=name), _PER_RECOVERY) for name in RECOVERIES}
    table = ds["candidate_value"]
    fields = [str(f) for f in ds["candidate_field"].values]
    candidates = [dict(zip(fields, (float(v) for v in row), strict=True)) for row in table.values]
    return {**per["optimised"], "recoveries": per,
            "naive_recapture_fraction": per["naive"]["recapture_fraction"],
            "naive_predicted_recapture": per["naive"]["predicted_recapture"],
            "initial_occupations": dict(zip(MODE_NAMES, at["initial_occupations"], strict=True)),
            "linear_radius_m": at["linear_radius_m"], "capture_radius_m": at["capture_radius_m"],
            "scan_largest_survivor_excursion_m": at["scan_largest_survivor_excursion_m"],
            "chosen": candidates[int(at["chosen_candidate"])], "candidates": candidates,
            "n_particles": at["n_particles"], "omega_c_rad_s": at["omega_c_rad_s"]}


def plot(ds: xr.Dataset) -> Figures:
    """``recovery``: Omega(t), excursions vs the capture radius, recapture, occupations."""
    fig, axes = new_figure(figsize=(14, 8), nrows=2, ncols=3)
    ax = axes.ravel()
    oc, r_cap = ds.attrs["omega_c_rad_s"], ds.attrs["capture_radius_m"]
    radii = ds["excursion_radius"].values * 1e6
    for i, name in enumerate(RECOVERIES):
        c = f"C{i}"
        rec = ds.sel(recovery=name)
        t = rec["time"].values * 1e6  # NaN-padded at the end: matplotlib draws nothing there
        ax[0].plot(rec["knot_time"] * 1e6, rec["knot_omega"] / oc, color=c,
                   label=math_label(str(rec["label"].values)))
        ax[1].semilogy(radii, rec["simulated_exceedance"], color=c, label=f"{name} simulated")
        ax[1].semilogy(radii, rec["predicted_exceedance"], "--", color=c, label=f"{name} linear")
        ax[2].plot(t, rec["inside_fraction"], color=c, label=name)
        tp = rec["predicted_time"].values * 1e6
        for k, ls in enumerate(("-", "--", ":")):
            ax[3 + i].semilogy(t, rec["occupation"].isel(mode=k), "o", ms=2, color=f"C{k}")
            ax[3 + i].semilogy(tp, rec["predicted_occupation"].isel(mode=k), ls, color=f"C{k}",
                               label=f"{MODE_NAMES[k]}")
            ax[3 + i].axhline(ds.attrs["initial_occupations"][k], color=f"C{k}", lw=0.5)
        ax[3 + i].axvline(float(rec["settle_time_s"]) * 1e6, color="k", lw=0.5)
        ax[3 + i].set(xlabel="time [µs]", ylabel="normal-mode occupation",
                      title=f"{name}: simulated (dots), predicted (lines)")
        ax[3 + i].legend(fontsize=7)
    ok = ds["scan_survived"].values > 0.5
    ax[5].plot(ds["scan_start_radius"].values[ok] * 1e6, ds["scan_excursion"].values[ok] * 1e6, "o",
               color="C2", ms=3, label="survived")
    ax[5].plot(ds["scan_start_radius"].values[~ok] * 1e6,
               np.minimum(ds["scan_excursion"].values[~ok], 2 * r_cap) * 1e6, "x", color="C3", ms=4,
               label="lost")
    for a in (ax[1], ax[5]):
        a.axhline(r_cap * 1e6, color="k", lw=0.5) if a is ax[5] else a.axvline(r_cap * 1e6, color="k", lw=0.5)
    ax[1].axvline(ds.attrs["linear_radius_m"] * 1e6, color="k", lw=0.5, ls=":")
    ax[0].set(xlabel="time [µs]", ylabel=OMEGA_RATIO, title="expansion + recovery")
    ax[0].legend(fontsize=7)
    ax[1].set(xlabel="radius $r$ [µm]", ylabel=r"$P(\max|r_\perp| > r)$ over the spin-up",
              ylim=(1e-3, 1.1), title="spin-up excursions (lines: linear, capture radius)")
    ax[1].legend(fontsize=7)
    ax[2].set(xlabel="time [µs]", ylabel="fraction inside the linear region", ylim=(0, 1.05),
              title="recapture (nonlinear plant)")
    ax[5].set(xlabel="start radius [µm] (at rest, rotating frame)", ylabel="excursion [µm]",
              title=r"capture scan at $\Omega_0$, no feedback")
    ax[5].legend(fontsize=7)
    return {"recovery": fig}


register(StudyKind("recovery", "recapture and re-cooling after a state expansion (spin-up, staged LQG), "
                   "optimised against the naive jump back, on the nonlinear plant", RecoveryParams,
                   compute, summarize, plot, check=_check_params))
