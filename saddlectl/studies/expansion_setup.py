"""What the expansion kinds (``expansion_*``, ``recovery``, ``quantum_expansion``) share: their parameters,
the stopping problem of those parameters and the Monte Carlo check of a protocol through the executor
(their other sweeps as tasks: :mod:`saddlectl.studies.expansion_tasks`).

Not a study kind: the kinds import from here, never from each other.
"""

from __future__ import annotations

import functools
import math
import time
from typing import Literal

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field, model_validator

from saddlectl.control.mpc import MpcController, MpcSettings
from saddlectl.errors import ConfigError, SolverError
from saddlectl.io.waveforms import write_waveform
from saddlectl.linear.gaussian import LinearGaussianModel
from saddlectl.protocols.gaussian import ExpansionObjective, initial_covariance
from saddlectl.protocols.optimal import ProblemSetup, optimal_ramp
from saddlectl.protocols.protocol import Protocol
from saddlectl.protocols.slow_stop import slow_stop
from saddlectl.studies.executors import TaskFailure
from saddlectl.studies.param_checks import (
    OmegaRatio,
    Plant,
    check_levels,
    check_rate,
    check_samples,
    check_steps,
)
from saddlectl.verification.protocols import ProtocolCheck, compare_with_prediction, simulate_protocol

__all__ = ["MPC_HOLD_S", "ExpansionParams", "InitialParams", "MpcControl", "MpcParams", "ObjectiveParams",
           "RampParams", "map_checked", "method_checks", "monte_carlo_check", "mpc_problem",
           "mpc_problem_filling", "setup_problem", "study_ramp"]

#: the MPC of the slow stop holds the particle this long after Omega reaches 0 [s]
MPC_HOLD_S = 1e-6


class ObjectiveParams(BaseModel):
    """:class:`~saddlectl.protocols.gaussian.ExpansionObjective` as study parameters."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    direction_rad: float = Field(default=0.0, ge=-2 * math.pi, le=2 * math.pi,
                                 description="lab direction [rad] of the expansion, within one turn")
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
    """The state at t = 0 (see :func:`~saddlectl.protocols.gaussian.initial_covariance`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    kind: Literal["lqg", "thermal", "tweezer", "ground"] = "lqg"
    input_weight: float = Field(default=100.0, gt=0)
    temperature_K: float | None = Field(default=None, gt=0, description="bath temperature [K] (kind thermal)")

    @model_validator(mode="after")
    def _thermal(self):
        if self.kind == "thermal" and self.temperature_K is None:
            raise ValueError("temperature_K: got None, expected a positive temperature for kind 'thermal'")
        return self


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
    """Parameters of ``expansion_ramp``: the smooth ramp, warm-started from a switching protocol."""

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


class MpcControl(BaseModel):
    """The MPC of the feedback forces during a slow stop (:class:`~saddlectl.control.mpc.MpcSettings`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    force_limit_N: float = Field(default=2e-15, gt=0, description="bound on each lab force component [N]")
    sample_rate_hz: float = Field(default=4e6, gt=0, description="MPC sample rate [Hz]")
    horizon: int = Field(default=12, ge=1, description="prediction horizon [samples]")
    input_weight: float = Field(default=1.0, gt=0)
    position_limit_m: float | None = Field(default=None, gt=0)


class MpcParams(MpcControl, ExpansionParams):
    """Parameters of ``expansion_mpc``: a slow stop held by MPC of the feedback forces, then released."""

    ramp_duration_s: float = Field(default=8e-6, gt=0,
                                   description="linear ramp omega0 -> 0 (snapped to the orientation)")
    expansion_s: float = Field(default=6e-6, gt=0, description="free expansion after release")
    qp: Literal["condensed", "cvxpy"] = Field(
        default="condensed", description="how the horizon QPs are solved (MpcSettings.qp)")

    @model_validator(mode="after")
    def _sampling(self):
        check_rate("sample_rate_hz", self.sample_rate_hz, "dt_s", self.dt_s)
        check_samples("ramp_duration_s", self.ramp_duration_s, "sample_rate_hz", self.sample_rate_hz)
        return self


def setup_problem(model, params: ExpansionParams) -> tuple[LinearGaussianModel, ProblemSetup, float]:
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


def mpc_problem(model, params: MpcParams):
    """(lgm, setup, Omega_c, the protocol with MPC, the same without feedback, MpcSettings, T).

    The slow linear ramp omega0 -> 0 (its duration snapped to the orientation target,
    :func:`~saddlectl.protocols.slow_stop.slow_stop`), held by the MPC until ``MPC_HOLD_S`` after
    Omega reaches 0, then released; shared by the study and by ``saddlectl export-mpc``.
    """
    lgm, setup, oc = setup_problem(model, params)
    stop = slow_stop(lgm, omega0_rad_s=setup.omega0_rad_s, ramp_duration_s=params.ramp_duration_s,
                     expansion_s=params.expansion_s, direction_rad=params.objective.direction_rad,
                     theta0_rad=params.theta0_rad, omega_max_rad_s=setup.omega_max_rad_s,
                     slew_limit_rad_s2=params.slew_limit_rad_s2, force_limit_N=params.force_limit_N,
                     hold_s=MPC_HOLD_S)
    settings = MpcSettings(sample_rate_hz=params.sample_rate_hz, horizon=params.horizon,
                           input_weight=params.input_weight, force_limit_N=params.force_limit_N,
                           position_limit_m=params.position_limit_m, qp=params.qp)
    return lgm, setup, oc, stop.with_feedback, stop.without_feedback, settings, stop.duration_s


def map_checked(ctx, fn, tasks: dict, desc: str, *, chunk_size: int = 1) -> dict:
    """``ctx.map(fn, tasks)`` (chunked) with the first failed task raised.

    Raises
    ------
    SolverError
        ``"<key>: <one-line error>"`` of the first task that raised.
    """
    results = ctx.map(fn, tasks, desc=desc, chunk_size=chunk_size)
    for key, result in results.items():
        if isinstance(result, TaskFailure):
            raise SolverError(f"{key}: {result.message}")
    return results


def mpc_problem_filling(model, params: MpcParams, duration_s: float):
    """:func:`mpc_problem` with the free expansion chosen so that the protocol ends at T [s].

    The ramp is snapped to the orientation, which changes its length: the expansion (from
    ``params.expansion_s``) is corrected once.

    Raises
    ------
    ConfigError
        The ramp leaves no time for an expansion before T (names ``params.mpc.ramp_duration_s``).
    """
    expansion = params.expansion_s
    for _ in range(2):
        if expansion <= 0:
            raise ConfigError(f"params.mpc.ramp_duration_s: got {params.ramp_duration_s!r}, expected "
                              f"less than duration_s - 1 us = {duration_s - MPC_HOLD_S:.6g} s")
        problem = mpc_problem(model, MpcParams.model_validate({**params.model_dump(),
                                                               "expansion_s": expansion}))
        expansion += duration_s - problem[-1]
    return problem


def monte_carlo_check(lgm, protocol: Protocol, p0, params: ExpansionParams, ctx, name: str,
                      predicted=None, *, controller=None, sample_rate_hz: float | None = None) -> xr.Dataset:
    """The Monte Carlo check of a protocol with the study's settings, through ``ctx.map``.

    One task ``monte_carlo/<name>`` (:func:`~saddlectl.verification.protocols.simulate_protocol`),
    compared here with ``predicted`` (default: the open-loop propagation from ``p0``,
    :func:`~saddlectl.verification.protocols.compare_with_prediction`); asks the runner to write the
    protocol's waveforms (``waveform_<name>.csv``, ``.npz``). With a controller (feedback in the
    loop) the run stops at T; its solve statistics, if it keeps them, become the attributes
    ``controller_solves``, ``controller_median_solve_time_s``, ``controller_active_force_fraction``
    and ``controller_statuses``.

    Raises
    ------
    SolverError
        The simulation failed (its one-line error).
    """
    feedback = controller is not None or sample_rate_hz is not None
    task = ProtocolCheck(lgm, protocol, p0, params.n_particles, ctx.seed, params.dt_s, params.plant,
                         0.0 if feedback else params.extend_s, params.n_snapshots,
                         params.objective.linear_fraction, controller, sample_rate_hz)
    key = f"monte_carlo/{name}"
    ensemble = ctx.map(simulate_protocol, {key: task}, desc=f"Monte Carlo {name}")[key]
    if isinstance(ensemble, TaskFailure):  # the check's own message (it names the protocol)
        raise SolverError(f"Monte Carlo check of {name}: {ensemble.message}")
    if predicted is None:
        def predicted(ts):
            return lgm.propagate(protocol, ts, p0)[1]
    check = compare_with_prediction(ensemble, predicted, protocol=protocol,
                                    n_particles=params.n_particles, plant=params.plant)
    if "controller" in ensemble:
        stats = ensemble["controller"]
        times = np.asarray(stats["solve_times_s"], float)
        check.attrs.update({
            "controller_solves": int(times.size),
            "controller_median_solve_time_s": float(np.median(times)) if times.size else math.nan,
            "controller_active_force_fraction": stats["active_force_fraction"],
            "controller_statuses": ", ".join(f"{k}: {v}" for k, v in stats["statuses"].items())})
    for fmt in ("csv", "npz"):
        ctx.export(f"waveform_{name}.{fmt}", functools.partial(
            write_waveform, protocol, sample_rate_hz=params.waveform_sample_rate_hz))
    return check


def method_checks(prediction, covariance0, params: ExpansionParams, ctx, name: str, *, settings=None,
                  n_particles: int | None = None) -> dict[str, xr.Dataset]:
    """The Monte Carlo checks (:func:`monte_carlo_check`) of one expansion method of ``quantum_expansion``.

    Without MPC ``settings`` (an open protocol, predicted by the open-loop propagation): ``{name:
    check}``, and for a released protocol also ``{name}_light_on``, the same knots with the light
    on to T (where that expansion leaves the linear region). With them (a
    :class:`~saddlectl.protocols.comparison.FeedbackReleasePrediction`): the protocol held by an
    :class:`~saddlectl.control.mpc.MpcController` of ``n_particles`` (default the study's),
    predicted by ``prediction.curves``.
    """
    lgm, pr = prediction.lgm, prediction.protocol
    if settings is None:
        checks = {name: monte_carlo_check(lgm, pr, covariance0, params, ctx, name)}
        if pr.light_off_s is not None:
            checks[f"{name}_light_on"] = monte_carlo_check(lgm, pr.light_on(), covariance0, params, ctx,
                                                           f"{name}_light_on")
        return checks
    n = n_particles or params.n_particles
    return {name: monte_carlo_check(
        lgm, pr, covariance0, params.model_copy(update={"n_particles": n}), ctx, name,
        predicted=lambda ts: prediction.curves(ts).covariances,
        controller=MpcController(lgm, pr, settings, n, covariance0), sample_rate_hz=settings.sample_rate_hz)}


def study_ramp(lgm, setup: ProblemSetup, params: RampParams, initial: Protocol):
    """(:func:`~saddlectl.protocols.optimal.optimal_ramp` from ``initial`` with the study's settings,
    its solve time [s])."""
    started = time.perf_counter()
    result = optimal_ramp(lgm, setup, intervals=params.intervals, initial=initial,
                          smoothing_weight=params.smoothing_weight, max_iter=params.max_iter,
                          rk4_step=params.rk4_step, exact_hessian=params.exact_hessian)
    return result, time.perf_counter() - started
