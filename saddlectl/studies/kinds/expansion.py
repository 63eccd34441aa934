"""Study kinds ``expansion_ramp``, ``expansion_switching`` and ``expansion_mpc``: stopping the rotation.

Each kind designs protocols that bring Omega from omega0 (the rotating trap the particle was
cooled in) to 0, so that the particle ends on the inverted potential along a chosen lab direction,
predicts the lab-frame covariance at T (linear-Gaussian model), runs every protocol on the
nonlinear simulator (Monte Carlo, :func:`saddlectl.protocols.monte_carlo.verify`) and writes the AOM
waveforms (``waveform_<protocol>.csv`` and ``.npz``) next to the results.

* ``expansion_ramp``: smooth optimal ramp (CasADi Opti + IPOPT, single shooting), compared with
  a naive linear ramp at the same T;
* ``expansion_switching``: optimal switching times for bang-bang sequences through given levels;
* ``expansion_mpc``: a slow (slew-limited) ramp through the unstable band held by LTV MPC of the
  feedback forces (condensed ensemble QPs, Clarabel for the constrained ones), released for the
  free expansion, against the same ramp without feedback.
"""

from __future__ import annotations

import functools
import math
import time
from typing import Literal

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field, model_validator

from saddlectl.control.mpc import MpcController, MpcSettings, predict_closed_loop
from saddlectl.io.waveforms import write_waveform
from saddlectl.protocols.gaussian import (
    ExpansionObjective,
    LinearGaussianModel,
    expansion_metrics,
    initial_covariance,
    predicted_metrics,
)
from saddlectl.protocols.monte_carlo import verify
from saddlectl.protocols.optimal import (
    ProblemSetup,
    optimal_ramp,
    optimal_switching,
    orientation_targets,
)
from saddlectl.protocols.protocol import Protocol
from saddlectl.studies.figures import OMEGA_RATIO, Figures, math_label, new_figure
from saddlectl.studies.param_checks import (
    OmegaRatio,
    Plant,
    check_levels,
    check_rate,
    check_rate_against_omega,
    check_samples,
    check_steps,
)
from saddlectl.studies.registry import StudyKind, register


class ObjectiveParams(BaseModel):
    """:class:`~saddlectl.protocols.gaussian.ExpansionObjective` as study parameters."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    direction_rad: float = 0.0
    perp_weight: float = Field(default=1.0, ge=0)
    axial_weight: float = Field(default=0.5, ge=0)
    linear_fraction: float = Field(default=0.1, gt=0, le=1)
    escape_probability_max: float = Field(default=0.01, gt=0, lt=1)
    quantity: Literal["spread", "coherence"] = Field(
        default="spread", description="maximised along direction_rad: the position spread or the "
        "coherence length (lab x or y)")
    purity_floor: float = Field(default=0.0, ge=0, lt=1,
                                description="least purity of the three-axis state at T (0: none)")


class InitialParams(BaseModel):
    """The state at t = 0 (see :meth:`LinearGaussianModel.initial_covariance`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    kind: Literal["lqg", "thermal", "tweezer", "ground"] = "lqg"
    input_weight: float = Field(default=100.0, gt=0)
    temperature_K: float | None = Field(default=None, gt=0)


class ExpansionParams(BaseModel):
    """Parameters shared by the expansion kinds."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    omega0_ratio: OmegaRatio = Field(default=1.5, description="omega0 / Omega_c")
    omega_max_ratio: OmegaRatio = Field(default=2.0, description="Omega_max / Omega_c")
    duration_s: float = Field(default=15e-6, gt=0)
    slew_limit_rad_s2: float = Field(default=1e12, gt=0)
    theta0_rad: float = Field(default=0.0, ge=-2 * math.pi, le=2 * math.pi,
                              description="saddle angle at t = 0 [rad], within one turn")
    objective: ObjectiveParams = ObjectiveParams()
    initial: InitialParams = InitialParams()
    n_particles: int = Field(default=500, ge=2)
    dt_s: float = Field(default=1e-9, gt=0)
    plant: Plant = "full"
    extend_s: float = Field(default=5e-6, ge=0, description="simulated beyond T")
    n_snapshots: int = Field(default=80, ge=2)
    waveform_sample_rate_hz: float = Field(default=100e6, gt=0)

    @model_validator(mode="after")
    def _expansion(self):
        if self.omega0_ratio > self.omega_max_ratio:
            raise ValueError(f"omega0_ratio: got {self.omega0_ratio:g}, expected at most "
                             f"omega_max_ratio = {self.omega_max_ratio:g}")
        check_steps("duration_s", self.duration_s, "dt_s", self.dt_s)
        check_samples("duration_s", self.duration_s, "waveform_sample_rate_hz",
                      self.waveform_sample_rate_hz)
        return self


class RampParams(ExpansionParams):
    warm_start_levels_omega_ratio: list[float] = Field(
        default=[1.5, 1.05, 0.0], description="levels of the switching protocol the ramp starts from")
    intervals: int = Field(default=30, ge=2)
    smoothing_weight: float = Field(default=0.1, ge=0)
    max_iter: int = Field(default=500, ge=1)
    rk4_step: float = Field(default=0.1, gt=0, le=1, description="RK4 step x fastest rate")
    exact_hessian: bool = Field(default=False, description="IPOPT with exact Hessians instead of L-BFGS "
                                "(optimal_ramp's exact_hessian: slower, may find another local optimum)")

    @model_validator(mode="after")
    def _warm_start(self):
        check_levels("warm_start_levels_omega_ratio", self.warm_start_levels_omega_ratio,
                     self.omega0_ratio, self.omega_max_ratio)
        return self


class SwitchingParams(ExpansionParams):
    levels_omega_ratio: list[list[float]] = Field(
        default=[[1.5, 0.0], [1.5, 1.05, 0.0]],
        description="level sequences in units of Omega_c (first omega0_ratio, last 0)")
    grid_points: int = Field(default=24, ge=2)
    max_iter: int = Field(default=200, ge=1)

    @model_validator(mode="after")
    def _levels(self):
        if not self.levels_omega_ratio:
            raise ValueError("levels_omega_ratio: got [], expected at least one level sequence")
        for i, levels in enumerate(self.levels_omega_ratio):
            check_levels(f"levels_omega_ratio.{i}", levels, self.omega0_ratio, self.omega_max_ratio)
        return self


class MpcParams(ExpansionParams):
    ramp_duration_s: float = Field(default=8e-6, gt=0,
                                   description="linear ramp omega0 -> 0 (snapped to the orientation)")
    expansion_s: float = Field(default=6e-6, gt=0, description="free expansion after release")
    force_limit_N: float = Field(default=2e-15, gt=0)
    sample_rate_hz: float = Field(default=4e6, gt=0)
    horizon: int = Field(default=12, ge=1)
    input_weight: float = Field(default=1.0, gt=0)
    position_limit_m: float | None = Field(default=None, gt=0)
    qp: Literal["condensed", "cvxpy"] = Field(
        default="condensed", description="how the horizon QPs are solved (MpcSettings.qp)")

    @model_validator(mode="after")
    def _sampling(self):
        check_rate("sample_rate_hz", self.sample_rate_hz, "dt_s", self.dt_s)
        check_samples("ramp_duration_s", self.ramp_duration_s, "sample_rate_hz", self.sample_rate_hz)
        return self


def check_mpc(params: MpcParams, setup_data: dict) -> None:
    """The MPC's sample rate against the rotation it starts from (Omega_c of the setup)."""
    check_rate_against_omega("params.sample_rate_hz", params.sample_rate_hz, "omega0_ratio",
                             params.omega0_ratio, setup_data)


# ---------------------------------------------------------------------- shared pieces
def setup_problem(model, params: ExpansionParams):
    """(LinearGaussianModel, ProblemSetup, Omega_c [rad/s]) of the expansion parameters."""
    lgm = LinearGaussianModel(model)
    oc = model.omega_c_closed_form()
    omega0 = params.omega0_ratio * oc
    ini = params.initial
    p0 = initial_covariance(lgm, omega0, theta_rad=params.theta0_rad, kind=ini.kind,
                            temperature_K=ini.temperature_K, input_weight=ini.input_weight)
    objective = ExpansionObjective(**params.objective.model_dump())
    setup = ProblemSetup(omega0, params.duration_s, params.omega_max_ratio * oc,
                         params.slew_limit_rad_s2, p0, objective, params.theta0_rad)
    return lgm, setup, oc


def _open_loop(lgm, protocol, p0):
    return lambda ts: lgm.propagate(protocol, ts, p0)[1]


def monte_carlo_check(lgm, protocol, p0, params, ctx, name, predicted=None, **sim):
    """:func:`verify` of a protocol with the study's settings; writes its waveforms (CSV, NPZ)."""
    n = min(params.n_particles, 24) if ctx.smoke else params.n_particles
    check = verify(lgm, protocol, p0, predicted or _open_loop(lgm, protocol, p0), n_particles=n,
                   seed=ctx.seed, dt_s=params.dt_s, plant=params.plant,
                   extend_s=0.0 if sim else params.extend_s, n_snapshots=params.n_snapshots,
                   linear_fraction=params.objective.linear_fraction,
                   show_progress=ctx.show_progress, **sim)
    for fmt in ("csv", "npz"):
        ctx.export(f"waveform_{name}.{fmt}", functools.partial(
            write_waveform, protocol, sample_rate_hz=params.waveform_sample_rate_hz))
    return check


def _protocol_dataset(name: str, protocol: Protocol, metrics: dict, check: xr.Dataset,
                      extra_attrs: dict | None = None) -> xr.Dataset:
    """One protocol's knots, metrics and Monte Carlo comparison, variables prefixed by its name."""
    ds = check.rename({v: f"{name}__{v}" for v in check.data_vars}).rename(
        {"time": f"{name}__time"})
    ds[f"{name}__knot_time"] = ((f"{name}__knot",), protocol.times_s, {"units": "s"})
    ds[f"{name}__knot_omega"] = ((f"{name}__knot",), protocol.omega_rad_s, {"units": "rad/s"})
    attrs = {f"{name}__{k}": v for k, v in check.attrs.items()}
    attrs.update({f"{name}__metric__{k}": v for k, v in metrics.items()})
    attrs.update({f"{name}__{k}": v for k, v in (extra_attrs or {}).items()})
    attrs.update({f"{name}__max_abs_domega_dt": protocol.max_abs_domega_dt,
                  f"{name}__slew_limit_rad_s2": protocol.slew_limit_rad_s2,
                  f"{name}__final_theta_rad": protocol.final_theta_rad,
                  f"{name}__label": protocol.label,
                  f"{name}__theta0_rad": protocol.theta0_rad,
                  f"{name}__omega_max_rad_s": protocol.omega_max_rad_s})
    for v in ds.coords:
        ds[v].attrs.setdefault("units", "1")
    ds.attrs = attrs
    return ds


def _names(ds: xr.Dataset) -> list[str]:
    return list(dict.fromkeys(k.split("__")[0] for k in ds.attrs if "__" in k))


def _protocol_summary(ds: xr.Dataset, name: str) -> dict:
    at = ds.attrs
    i = at[f"{name}__index_at_T"]

    def per_axis(var):
        return {a: float(ds[f"{name}__{var}"].isel({f"{name}__time": i}).sel(axis=a))
                for a in ("x", "y", "z")}

    metrics = {k.split("__metric__")[1]: v for k, v in at.items() if k.startswith(f"{name}__metric__")}
    return {
        "label": at[f"{name}__label"],
        "predicted_position_std_m": per_axis("predicted_std"),
        "simulated_position_std_m": per_axis("simulated_std"),
        "std_ratio_at_T": per_axis("std_ratio"),
        "std_ratio_sigma_at_T": float(ds[f"{name}__std_ratio_sigma"].isel({f"{name}__time": i}).max()),
        "survival_fraction": at[f"{name}__survival_fraction"],
        "linear_failure_time_s": at[f"{name}__linear_failure_time_s"],
        "simulated_outside_linear_fraction": float(
            ds[f"{name}__outside_linear_fraction"].isel({f"{name}__time": i})),
        "max_abs_domega_dt": at[f"{name}__max_abs_domega_dt"],
        "slew_limit_rad_s2": at[f"{name}__slew_limit_rad_s2"],
        "objective": metrics,
        **{k.split("__", 1)[1]: v for k, v in at.items()
           if k.startswith(f"{name}__solver_") or k.startswith(f"{name}__mpc_")},
    }


def summarize(ds: xr.Dataset) -> dict:
    """Top-level keys of the main protocol plus every protocol under ``protocols``."""
    names = _names(ds)
    main = ds.attrs["main_protocol"]
    per = {n: _protocol_summary(ds, n) for n in names}
    return {**per[main], "main_protocol": main, "protocols": per,
            "omega_c_rad_s": ds.attrs["omega_c_rad_s"]}


def plot(ds: xr.Dataset) -> Figures:
    names = _names(ds)
    fig, axes = new_figure(figsize=(13, 4), nrows=1, ncols=3)
    oc = ds.attrs["omega_c_rad_s"]
    for i, name in enumerate(names):
        c = f"C{i}"
        axes[0].plot(ds[f"{name}__knot_time"] * 1e6, ds[f"{name}__knot_omega"] / oc, color=c,
                     label=math_label(ds.attrs[f"{name}__label"]))
        t = ds[f"{name}__time"] * 1e6
        for axis, ls in (("x", "-"), ("y", "--")):
            axes[1].semilogy(t, ds[f"{name}__simulated_std"].sel(axis=axis) * 1e9, ls, color=c, lw=1)
            axes[1].semilogy(t, ds[f"{name}__predicted_std"].sel(axis=axis) * 1e9, ls, color="k",
                             lw=0.5)
            axes[2].plot(t, ds[f"{name}__std_ratio"].sel(axis=axis), ls, color=c,
                         label=f"{name} {axis}")
    axes[0].axhline(1.0, color="gray", lw=0.5)
    axes[0].set(xlabel="time [µs]", ylabel=OMEGA_RATIO, title="protocols")
    axes[0].legend(fontsize=7)
    axes[1].set(xlabel="time [µs]", ylabel="lab position std [nm]",
                title="simulated (colour) vs linear prediction (black); $x$ solid, $y$ dashed")
    axes[2].axhline(1.0, color="k", lw=0.5)
    axes[2].set(xlabel="time [µs]", ylabel="simulated / predicted std", ylim=(0, 2))
    axes[2].legend(fontsize=7)
    return {"expansion": fig}


def _merge(parts: list[xr.Dataset], main: str, oc: float, extra: dict | None = None) -> xr.Dataset:
    ds = xr.merge(parts, combine_attrs="no_conflicts")
    ds.attrs.update({"main_protocol": main, "omega_c_rad_s": oc, **(extra or {})})
    return ds


# ---------------------------------------------------------------------- expansion_ramp
def study_ramp(lgm, setup, params: RampParams, initial: Protocol, ctx):
    """(:func:`optimal_ramp` from ``initial`` with the study's settings, its solve time [s])."""
    started = time.perf_counter()
    result = optimal_ramp(lgm, setup, intervals=6 if ctx.smoke else params.intervals,
                          initial=initial, smoothing_weight=params.smoothing_weight,
                          max_iter=5 if ctx.smoke else params.max_iter, rk4_step=params.rk4_step,
                          exact_hessian=params.exact_hessian)
    return result, time.perf_counter() - started


def compute_ramp(model, params: RampParams, ctx) -> xr.Dataset:
    lgm, setup, oc = setup_problem(model, params)
    levels = [r * oc for r in params.warm_start_levels_omega_ratio]
    levels[0] = setup.omega0_rad_s
    switching = optimal_switching(lgm, setup, levels, grid_points=6 if ctx.smoke else 12,
                                  starts=1 if ctx.smoke else 4, max_iter=10 if ctx.smoke else 200)
    result, solve_time = study_ramp(lgm, setup, params, switching.protocol, ctx)
    # naive: one linear ramp over the whole T (stopped exactly at T)
    naive = Protocol(np.array([0.0, setup.duration_s]), np.array([setup.omega0_rad_s, 0.0]),
                     **setup.protocol_kwargs("naive linear ramp over T")).check()
    parts = []
    for name, pr, metrics, extra in (
            ("smooth", result.protocol, result.metrics,
             {"solver_status": result.status, "solver_iterations": result.iterations,
              "solver_hessian": "exact" if params.exact_hessian else "L-BFGS",
              "solver_kkt_residual": result.kkt_residual, "solver_time_s": solve_time,
              "solver_objective": result.solver_objective,
              "solver_initial_objective": result.initial_metrics["objective_J"]}),
            ("switching", switching.protocol, switching.metrics,
             {"solver_status": switching.status, "solver_objective": switching.solver_objective}),
            ("naive", naive, _metrics(lgm, setup, naive), {})):
        check = monte_carlo_check(lgm, pr, setup.covariance0, params, ctx, name)
        parts.append(_protocol_dataset(name, pr, metrics, check, extra))
    return _merge(parts, "smooth", oc)


def _metrics(lgm, setup, protocol):
    return predicted_metrics(lgm, setup.objective, protocol, setup.covariance0)


# ---------------------------------------------------------------------- expansion_switching
def compute_switching(model, params: SwitchingParams, ctx) -> xr.Dataset:
    lgm, setup, oc = setup_problem(model, params)
    parts, best = [], None
    for i, ratios in enumerate(params.levels_omega_ratio):
        levels = [r * oc for r in ratios]
        levels[0] = setup.omega0_rad_s
        result = optimal_switching(lgm, setup, levels,
                                   grid_points=6 if ctx.smoke else params.grid_points,
                                   starts=1 if ctx.smoke else 4,
                                   max_iter=10 if ctx.smoke else params.max_iter)
        name = f"switching{i}"
        check = monte_carlo_check(lgm, result.protocol, setup.covariance0, params, ctx, name)
        parts.append(_protocol_dataset(
            name, result.protocol, result.metrics, check,
            {"solver_status": result.status, "solver_iterations": result.iterations,
             "solver_objective": result.solver_objective,
             "solver_levels_omega_ratio": np.asarray(ratios, float)}))
        if best is None or result.metrics["objective_J"] < best[1]:
            best = (name, result.metrics["objective_J"])
    return _merge(parts, best[0], oc)


# ---------------------------------------------------------------------- expansion_mpc
def mpc_problem(model, params: MpcParams):
    """(lgm, setup, Omega_c, the protocol with MPC, the same without feedback, MpcSettings, T).

    The slow linear ramp omega0 -> 0 (its duration snapped to the orientation target), held by the
    MPC until a microsecond after Omega reaches 0, then released; shared by the study and by
    ``saddlectl export-mpc``.
    """
    lgm, setup, oc = setup_problem(model, params)
    w0 = setup.omega0_rad_s
    # a linear ramp omega0 -> 0 over tau turns the saddle by omega0 tau / 2: snap tau to orientation
    start = params.theta0_rad
    targets = orientation_targets(lgm, params.objective.direction_rad, start,
                                  start + w0 * params.ramp_duration_s)
    durations = 2.0 * (targets - start) / w0
    durations = durations[durations > 0]
    tau = float(durations[np.argmin(np.abs(durations - params.ramp_duration_s))])
    hold = 1e-6
    total = tau + hold + params.expansion_s
    kwargs = {"omega_max_rad_s": setup.omega_max_rad_s,
              "slew_limit_rad_s2": max(params.slew_limit_rad_s2, w0 / tau),
              "theta0_rad": params.theta0_rad}
    knots_t = np.array([0.0, tau, total])
    knots_w = np.array([w0, 0.0, 0.0])
    with_fb = Protocol(knots_t, knots_w, feedback_windows_s=((0.0, tau + hold),),
                       force_limit_N=params.force_limit_N, label="slow ramp held by MPC, feedback off after",
                       **kwargs).check()
    without = Protocol(knots_t, knots_w, label="slow ramp, no feedback", **kwargs).check()
    settings = MpcSettings(sample_rate_hz=params.sample_rate_hz, horizon=params.horizon,
                           input_weight=params.input_weight, force_limit_N=params.force_limit_N,
                           position_limit_m=params.position_limit_m, qp=params.qp)
    return lgm, setup, oc, with_fb, without, settings, total


def compute_mpc(model, params: MpcParams, ctx) -> xr.Dataset:
    lgm, setup, oc, with_fb, without, settings, total = mpc_problem(model, params)
    p0 = setup.covariance0
    n_fb = math.ceil(total * params.sample_rate_hz) + 1
    closed = predict_closed_loop(lgm, with_fb, settings, p0, n_fb)

    def predicted(ts):
        return closed[np.clip(np.rint(np.asarray(ts) * params.sample_rate_hz).astype(int), 0, n_fb)]

    n = min(params.n_particles, 12) if ctx.smoke else params.n_particles
    controller = MpcController(lgm, with_fb, settings, n, p0)
    check = monte_carlo_check(lgm, with_fb, p0, params.model_copy(update={"n_particles": n}), ctx, "mpc",
                   predicted=predicted, controller=controller,
                   sample_rate_hz=params.sample_rate_hz)
    times = np.asarray(controller.solve_times_s)
    mpc_attrs = {"mpc_solves": int(times.size),
                 "mpc_median_solve_time_s": float(np.median(times)) if times.size else math.nan,
                 "mpc_active_force_fraction": float(controller.active_force_fraction),
                 "mpc_statuses": ", ".join(f"{k}: {v}" for k, v in controller.statuses.items()),
                 "mpc_force_limit_N": params.force_limit_N,
                 "mpc_sample_rate_hz": params.sample_rate_hz}
    metrics_fb = expansion_metrics(lgm, setup.objective, p0, closed[-1], with_fb.final_theta_rad)
    parts = [_protocol_dataset("mpc", with_fb, metrics_fb, check, mpc_attrs)]
    check_free = monte_carlo_check(lgm, without, p0, params.model_copy(update={"extend_s": 0.0}), ctx, "free")
    parts.append(_protocol_dataset("free", without, _metrics(lgm, setup, without), check_free))
    return _merge(parts, "mpc", oc)


register(StudyKind("expansion_ramp", "smooth optimal stop of the rotation (CasADi + IPOPT) for "
                   "state expansion, verified by Monte Carlo", RampParams, compute_ramp,
                   summarize, plot))
register(StudyKind("expansion_switching", "optimal switching times of bang-bang Omega sequences "
                   "for state expansion, verified by Monte Carlo", SwitchingParams,
                   compute_switching, summarize, plot))
register(StudyKind("expansion_mpc", "slow stop held by LTV MPC of the feedback forces (condensed "
                   "QPs, Clarabel), released for expansion, verified on the simulator", MpcParams,
                   compute_mpc, summarize, plot, check=check_mpc))
