"""Study kind ``quantum_expansion``: state expansion in quantum units, against the alternatives.

From the feedback-cooled state (the LTI LQG closed loop switched off at t = 0; its normal-mode
occupations are reported) three methods stop the rotation so that the state expands along a lab
axis, maximising the coherence length xi at T under the purity floor and the escape bound, and,
with ``release``, switching the light off once the rotation has stopped (free flight to T):
``switching`` (:func:`~saddlectl.protocols.optimal.optimal_switching`, the light-off time optimised
with the dwell times), ``smooth`` (:func:`~saddlectl.protocols.optimal.optimal_ramp` warm-started
from it) and ``mpc`` (the slow stop of ``expansion_mpc`` held by LTV MPC, its expansion filling T,
the best of its ramps and ``n_release`` light-off times, searched through the executor:
:func:`~saddlectl.studies.expansion_tasks.mpc_release_method`). At equal T they are compared with
free expansion and a same-power Gaussian tweezer lowered at the slew limit
(:mod:`saddlectl.protocols.baselines`).

For each: the Gaussian curves (the gas quadratic), the exact coherence function at T with the gas
as collisions beside them (``gaussian_*``), the decoherence split (gas only, recoil only, none) and,
for a protocol, the same knots with the light on to T (:mod:`saddlectl.protocols.comparison`).
Every protocol runs on the nonlinear simulator from Gaussian samples of the initial covariance (its
Wigner function) and the simulated spread is compared with the prediction
(``linear_failure_time_s``, :mod:`saddlectl.verification.protocols`).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
import xarray as xr
from pydantic import Field, model_validator

from saddlectl.errors import ConfigError
from saddlectl.protocols.baselines import FreeExpansionPrediction, same_power_tweezer
from saddlectl.protocols.coherence_function import gas_decoherence_of
from saddlectl.protocols.comparison import (
    NOISES,
    OpenLoopPrediction,
    coherence_figures,
    escape_probability,
    light_on_figures,
)
from saddlectl.protocols.gaussian import peak_separation_m
from saddlectl.quantum.gaussian_states import LAB_AXES, GaussianState
from saddlectl.quantum.normal_modes import MODE_NAMES, normal_modes
from saddlectl.studies.comparison_dataset import (
    check_summary,
    check_variables,
    figures_summary,
    method_figures,
    method_scalars,
    method_variables,
    per_axis,
    protocol_extras,
    protocol_variables,
)
from saddlectl.studies.expansion_setup import (
    MPC_HOLD_S,
    ExpansionParams,
    MpcControl,
    MpcParams,
    ObjectiveParams,
    RampParams,
    method_checks,
    setup_problem,
    study_ramp,
)
from saddlectl.studies.expansion_tasks import mpc_release_method, optimal_switchings
from saddlectl.studies.figures import OMEGA_RATIO, Figures, math_label, new_figure
from saddlectl.studies.param_checks import (
    check_before,
    check_rate,
    check_rate_against_omega,
    check_samples,
)
from saddlectl.studies.registry import StudyKind, register
from saddlectl.verification.protocols import figures_at_T

#: separations of the stored coherence functions, in units of their Gaussian part's xi
SEPARATION_RATIOS = np.linspace(0.0, 3.0, 41)


class MpcOptions(MpcControl):
    """The MPC method: a slow stop held by LTV MPC, released for the rest of T (``expansion_mpc``)."""

    enabled: bool = True
    ramp_duration_s: list[float] = Field(
        default=[3e-6, 4e-6, 6e-6, 8e-6], min_length=1,
        description="candidate durations [s] of the linear ramp omega0 -> 0 (each snapped to the "
        "orientation); the one with the largest admissible coherence length at T is taken")
    n_particles: int | None = Field(default=None, ge=2, description="particles of its Monte Carlo "
                                    "check (default: the study's n_particles)")


class QuantumExpansionParams(RampParams):
    """Parameters of ``quantum_expansion``: those of ``expansion_ramp`` and the comparisons."""

    axis: Literal["x", "y"] = Field(default="x", description="lab axis of the expansion")
    objective: ObjectiveParams = ObjectiveParams(quantity="coherence", perp_weight=0.0,
                                                 axial_weight=0.0, purity_floor=1e-3)
    release: bool = Field(default=True, description="the protocols may switch the light off once "
                          "the rotation has stopped (free flight to T)")
    tweezer_final_ratio: float = Field(default=0.2, gt=0, le=1,
                                       description="tweezer frequency at the end / at the start")
    n_times: int = Field(default=121, ge=3, description="times of the predicted curves on [0, T]")
    n_release: int = Field(default=24, ge=2, description="light-off times tried for the MPC method")
    switching_grid_points: int = Field(default=8, ge=2, description="dwell-time grid of the switching "
                                       "protocol's warm start (optimal_switching)")
    switching_starts: int = Field(default=2, ge=1, description="starts of the switching optimiser")
    switching_max_iter: int = Field(default=200, ge=1, description="IPOPT iterations of the switching")
    mpc: MpcOptions = MpcOptions()

    @model_validator(mode="after")
    def _mpc_ramps(self):
        # also when disabled: the options must stay valid for a run that enables them
        check_rate("mpc.sample_rate_hz", self.mpc.sample_rate_hz, "dt_s", self.dt_s)
        for i, ramp in enumerate(self.mpc.ramp_duration_s):
            check_before(f"mpc.ramp_duration_s.{i}", ramp, "duration_s - 1 us",
                         self.duration_s - MPC_HOLD_S)
            check_samples(f"mpc.ramp_duration_s.{i}", ramp, "mpc.sample_rate_hz",
                          self.mpc.sample_rate_hz)
        return self


def _check_params(params: QuantumExpansionParams, setup_data: dict) -> None:
    check_rate_against_omega("params.mpc.sample_rate_hz", params.mpc.sample_rate_hz, "omega0_ratio",
                             params.omega0_ratio, setup_data)
    direction = params.objective.direction_rad
    expected = 0.0 if params.axis == "x" else math.pi / 2
    if abs(math.remainder(direction - expected, math.pi)) > 1e-12:
        raise ConfigError(f"params.objective.direction_rad: got {direction!r}, expected {expected:.6g} "
                          f"(the direction of params.axis = {params.axis!r})")


def _mpc_params(params: QuantumExpansionParams, ramp_duration_s: float) -> MpcParams:
    """The ``expansion_mpc`` parameters of one ramp, its expansion the first guess filling T."""
    base = {key: getattr(params, key) for key in ExpansionParams.model_fields}
    options = params.mpc.model_dump(exclude={"enabled", "ramp_duration_s", "n_particles"})
    return MpcParams(**base, **options, ramp_duration_s=ramp_duration_s,
                     expansion_s=params.duration_s - ramp_duration_s - MPC_HOLD_S)


def _solver_attrs(result, solve_time_s: float) -> dict:
    return {"solver_status": result.status, "solver_iterations": result.iterations,
            "solver_time_s": solve_time_s, "solver_kkt_residual": result.kkt_residual}


def _nan_if_none(value):
    return math.nan if value is None else float(value)


def compute(model, params: QuantumExpansionParams, ctx) -> xr.Dataset:
    """Protocols, their quantum figures (with the decoherence split and the light on), baselines."""
    lgm, setup, oc = setup_problem(model, params)
    k, p0, T = LAB_AXES.index(params.axis), setup.covariance0, params.duration_s
    state0 = GaussianState.from_lab(p0, theta_rad=params.theta0_rad, omega_rad_s=setup.omega0_rad_s,
                                    mass_kg=lgm.mass_kg)
    occupations0 = state0.occupations(normal_modes(model, setup.omega0_rad_s))
    switching, switching_time = optimal_switchings(
        model, params, ctx, {"switching": params.warm_start_levels_omega_ratio}, release=params.release,
        grid_points=params.switching_grid_points, starts=params.switching_starts,
        max_iter=params.switching_max_iter)["switching"]
    ramp, ramp_time = study_ramp(lgm, setup, params, switching.protocol)
    times = np.linspace(0.0, T, params.n_times)
    radius = params.objective.linear_fraction * peak_separation_m(model)
    methods = {name: (OpenLoopPrediction(lgm, result.protocol, p0, T, k), None, _solver_attrs(result, t_s))
               for name, result, t_s in (("switching", switching, switching_time),
                                         ("smooth", ramp, ramp_time))}
    if params.mpc.enabled:
        methods["mpc"] = mpc_release_method(model, ctx, {tau: _mpc_params(params, tau) for tau in
                                                         params.mpc.ramp_duration_s}, duration_s=T,
                                            n_release=params.n_release, release=params.release, axis=k)
    figures, rows, checks = {}, [], {}
    for name, (prediction, settings, extra) in methods.items():
        pr, fig = prediction.protocol, coherence_figures(prediction, times)
        figures[name] = method_figures(fig)
        gain_on, purity_on = light_on_figures(prediction)
        found = method_checks(prediction, p0, params, ctx, name, settings=settings,
                              n_particles=params.mpc.n_particles)
        checks.update({key: figures_at_T(check) for key, check in found.items()})
        if settings is not None:
            extra = {**extra, "active_force_fraction": found[name].attrs["controller_active_force_fraction"]}
        rows.append({"knot_time": pr.times_s, "knot_omega": pr.omega_rad_s, "label": pr.label,
                     "escape_probability": escape_probability(fig.curves, radius),
                     "light_off_s": _nan_if_none(pr.light_off_s), "stop_time_s": pr.stop_time_s,
                     "decoherence_factor": fig.decoherence_factor,
                     "gaussian_decoherence_factor": fig.gaussian_decoherence_factor,
                     "light_on_coherence_length_gain": gain_on, "light_on_purity_final": purity_on, **extra})
    gas = gas_decoherence_of(model)
    baselines = {"free": FreeExpansionPrediction(p0, lgm.mass_kg, model.damping_rate_per_s, lgm.gas_noise,
                                                 gas, T, k),
                 "tweezer": same_power_tweezer(model, p0, slew_limit_rad_s2=params.slew_limit_rad_s2,
                                               final_ratio=params.tweezer_final_ratio, decoherence=gas,
                                               duration_s=T, axis=k)}
    figures.update({name: method_figures(coherence_figures(p, times)) for name, p in baselines.items()})
    tweezer = baselines["tweezer"].tweezer
    data = {**method_variables(figures), **protocol_variables(rows), **check_variables(checks)}
    data["tweezer_frequencies"] = (("axis",), tweezer.frequencies_rad_s / (2 * math.pi), {"units": "Hz"})
    data["tweezer_initial_occupation"] = (("axis",), np.asarray(tweezer.initial_occupation, float),
                                          {"units": "1"})
    ds = xr.Dataset(data, coords={
        "time": ("time", times, {"units": "s"}), "axis": ("axis", list(LAB_AXES), {"units": "1"}),
        "separation_ratio": ("separation_ratio", SEPARATION_RATIOS, {
            "units": "1", "long_name": "separation / Gaussian-part xi"}),
        "method": ("method", list(figures)), "protocol": ("protocol", list(methods)),
        "noise": ("noise", list(NOISES)), "check": ("check", list(checks))})
    for v in ds.coords:
        ds[v].attrs.setdefault("units", "1")
    ds.attrs = {"axis": params.axis, "omega_c_rad_s": oc, "initial_occupations": occupations0.tolist(),
                "initial_purity": state0.purity(), "purity_floor": params.objective.purity_floor,
                "objective_quantity": params.objective.quantity,
                "tweezer_ramp_time_s": tweezer.ramp_time_s}
    return ds


def _none_if_nan(value):
    return None if value is None or (isinstance(value, float) and math.isnan(value)) else value


def summarize(ds: xr.Dataset) -> dict:
    """The protocol with the largest coherence gain at top level, every protocol and baseline below."""
    at = ds.attrs
    per = {}
    names = [str(n) for n in ds.protocol.values]
    for name in names:
        figures = figures_summary(ds, name)
        decoherence = figures.pop("decoherence")
        p = ds.sel(protocol=name)
        per[name] = {
            "label": str(p.label.values), **figures,
            "light_off_s": _none_if_nan(float(p.light_off_s)),
            "stop_time_s": float(p.stop_time_s),
            "light_on": {"coherence_length_gain": float(p.light_on_coherence_length_gain),
                         "purity_final": float(p.light_on_purity_final),
                         **check_summary(ds, f"{name}_light_on")},
            "decoherence": decoherence | {"factor": float(p.decoherence_factor),
                                          "gaussian_factor": float(p.gaussian_decoherence_factor)},
            "predicted_position_std_m": per_axis(
                ds.predicted_position_std.sel({"method": name}).values[-1].tolist()),
            **check_summary(ds, name, mc_predicted=False), **protocol_extras(ds, name)}
    main = max(names, key=lambda n: per[n]["coherence_length_gain"])
    free, tweezer = figures_summary(ds, "free"), figures_summary(ds, "tweezer")
    return {**per[main], "main_protocol": main, "protocols": per,
            "axis": at["axis"], "purity_floor": at["purity_floor"],
            "objective_quantity": at["objective_quantity"],
            "free_expansion_coherence_gain": free["coherence_length_gain"],
            "free_expansion_gaussian_coherence_gain": free["gaussian_coherence_length_gain"],
            "tweezer_coherence_gain": tweezer["coherence_length_gain"],
            "tweezer_gaussian_coherence_gain": tweezer["gaussian_coherence_length_gain"],
            "free_expansion_purity_final": free["purity_final"],
            "free_expansion_gaussian_purity_final": free["gaussian_purity_final"],
            "free_expansion_decoherence": free["decoherence"],
            "tweezer_purity_final": tweezer["purity_final"],
            "tweezer_gaussian_purity_final": tweezer["gaussian_purity_final"],
            "tweezer": {**method_scalars(ds, "tweezer"),
                        "tweezer_frequencies_hz": ds.tweezer_frequencies.values.tolist(),
                        "tweezer_ramp_time_s": at["tweezer_ramp_time_s"],
                        "tweezer_initial_occupation": ds.tweezer_initial_occupation.values.tolist()},
            "initial_occupations": dict(zip(MODE_NAMES, at["initial_occupations"], strict=True)),
            "initial_purity": at["initial_purity"],
            "omega_c_rad_s": at["omega_c_rad_s"]}


def plot(ds: xr.Dataset) -> Figures:
    """``quantum_expansion``: the protocols (light-off dotted), coherence length and purity."""
    fig, axes = new_figure(figsize=(17, 4), nrows=1, ncols=4)
    t = ds.time.values * 1e6
    oc = ds.attrs["omega_c_rad_s"]
    names = [str(n) for n in ds.protocol.values]
    for i, name in enumerate(str(n) for n in ds.method.values):
        c, m = f"C{i}", ds.sel({"method": name})
        if name in names:
            p = ds.sel(protocol=name)
            axes[0].plot(p.knot_time * 1e6, p.knot_omega / oc, color=c, label=math_label(str(p.label.values)))
            off = float(p.light_off_s)
            if not math.isnan(off):
                for ax in axes:
                    ax.axvline(off * 1e6, color=c, ls=":", lw=1)
        xi = m.coherence_length.values
        axes[1].semilogy(t, xi / xi[0], color=c, label=name)
        axes[2].semilogy(t, m.purity, color=c, label=name)
        delta = ds.separation_ratio.values * float(m.gaussian_part_coherence_length_m) * 1e12
        axes[3].plot(delta, m.coherence_function, color=c, label=name)
        axes[3].plot(delta, np.exp(-(delta / (xi[-1] * 1e12)) ** 2), color=c, ls="--", lw=1)
    floor = ds.attrs["purity_floor"]
    if floor > 0:
        axes[2].axhline(floor, color="k", lw=0.5, ls="--", label="purity floor")
    axes[0].set(xlabel="time [µs]", ylabel=OMEGA_RATIO, title="protocols (dotted: light off)")
    axes[0].legend(fontsize=7)
    axes[1].set(xlabel="time [µs]", ylabel=rf"$\xi/\xi_0$ (lab ${ds.attrs['axis']}$)",
                title=r"coherence length $\xi$")
    axes[1].legend(fontsize=7)
    axes[2].set(xlabel="time [µs]", ylabel="purity", title="purity of the three-axis state")
    axes[2].legend(fontsize=7)
    axes[3].axhline(math.exp(-1), color="k", lw=0.5, ls=":")
    axes[3].set(xlabel=r"separation $\Delta$ [pm]", ylabel=r"$|\rho(\Delta/2, -\Delta/2)| / \rho(0, 0)$",
                title="coherence function at T (dashed: quadratic gas)")
    axes[3].legend(fontsize=7)
    return {"quantum_expansion": fig}


register(StudyKind("quantum_expansion", "state expansion in quantum units (coherence length, purity) "
                   "against free expansion and a lowered tweezer, verified by Monte Carlo",
                   QuantumExpansionParams, compute, summarize, plot, check=_check_params))
