"""Study kind ``quantum_expansion``: state expansion in quantum units, against the alternatives.

From the feedback-cooled state of the rotating saddle (the LTI LQG closed loop, switched off at
t = 0; its normal-mode occupations are reported), the expansion protocols stop the rotation so
that the state expands along a lab axis on the inverted potential. They maximise the coherence
length xi along the axis at T (the objective's ``quantity``, default ``coherence``) subject to the
purity floor of the three-axis state at T and the escape bound, and, with ``release``, switch the
light off once the rotation has stopped (a free flight to T: gas only, no recoil):

* ``switching``: optimal switching through the levels, the light-off time optimised with the
  dwell times (:func:`~saddlectl.protocols.optimal.optimal_switching`, ``release=True``);
* ``smooth``: the optimal ramp warm-started from it, with its light-off time
  (:func:`~saddlectl.protocols.optimal.optimal_ramp`);
* ``mpc``: the slow stop of ``expansion_mpc`` held by LTV MPC, its free expansion filling T; the
  light-off time is the best of ``n_release`` times after the feedback window (and light on to T)
  under the same constraints. Predicted by the unconstrained closed loop up to the end of the
  feedback window and by the open saddle (then free flight) from that still compact state.

The optimisers carry the determinants and ln det P as states
(:class:`~saddlectl.protocols.optimal.CovarianceIntegrator`); every reported curve comes from the
adaptive propagation of :func:`~saddlectl.protocols.coherence.propagate_coherence` (the Gaussian
model, the gas decoherence quadratic), and the figures at T (xi, purity, the coherence function)
from the exact coherence function with the gas as collisions
(:mod:`saddlectl.protocols.coherence_function`), the Gaussian ones beside them (``gaussian_*``).
At equal T the protocols are compared with (:mod:`saddlectl.protocols.baselines`)

* free expansion: the light switched off at t = 0 (gas damping and gas noise only), where xi
  grows linearly in t once t exceeds the inverse frequency;
* a Gaussian tweezer of the same power whose frequencies are lowered as fast as the slew allows
  (dw/dt = slew) to ``tweezer_final_ratio`` of their initial values and held, starting with the
  saddle state's reduced purity on each axis (recoil noise scaled with the power, ~w^2).

Decoherence: each protocol's xi at T is recomputed with the gas noise only, the recoil only (no
noise after the light-off) and no noise; the ratios say which limits it, and the same knots with
the light on to T say what the release gains. Non-linearity: every protocol runs on the nonlinear
simulator (the light switched off there too) from Gaussian samples of the initial covariance (the
Wigner function of a Gaussian state is the Gaussian of its symmetrised covariance) and the
simulated position spread is compared with the prediction (``linear_failure_time_s``: where they
part, :func:`saddlectl.verification.protocols.verify`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field, model_validator

from saddlectl.control.mpc import MpcController, predict_closed_loop
from saddlectl.errors import ConfigError
from saddlectl.linear.gaussian import velocity_noise
from saddlectl.protocols.baselines import LoweredTweezer, free_expansion, free_expansion_exact
from saddlectl.protocols.coherence import (
    CoherencePropagation,
    protocol_coherence,
)
from saddlectl.protocols.coherence_function import (
    gas_decoherence_of,
    protocol_exact_coherence,
)
from saddlectl.protocols.feedback_release import feedback_then_open_coherence, feedback_then_open_exact
from saddlectl.protocols.gaussian import peak_separation_m, transverse_escape_probability
from saddlectl.protocols.optimal import optimal_switching
from saddlectl.protocols.protocol import Protocol
from saddlectl.quantum.gaussian_states import LAB_AXES, GaussianState
from saddlectl.quantum.normal_modes import MODE_NAMES, normal_modes
from saddlectl.studies.expansion_setup import (
    ExpansionParams,
    MpcParams,
    ObjectiveParams,
    RampParams,
    monte_carlo_check,
    mpc_problem,
    setup_problem,
    study_ramp,
)
from saddlectl.studies.figures import OMEGA_RATIO, Figures, math_label, new_figure
from saddlectl.studies.param_checks import (
    check_before,
    check_rate,
    check_rate_against_omega,
    check_samples,
)
from saddlectl.studies.registry import StudyKind, register

BASELINES = ("free", "tweezer")
NOISES = ("gas", "recoil", "none")


#: mpc_problem holds the MPC for 1 us after Omega reaches 0 [s]
MPC_HOLD_S = 1e-6


class MpcOptions(BaseModel):
    """The MPC method: a slow stop held by LTV MPC, released for the rest of T (``expansion_mpc``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    enabled: bool = True
    ramp_duration_s: list[float] = Field(
        default=[3e-6, 4e-6, 6e-6, 8e-6], min_length=1,
        description="candidate durations [s] of the linear ramp omega0 -> 0 (each snapped to the "
        "orientation); the one with the largest admissible coherence length at T is taken")
    force_limit_N: float = Field(default=2e-15, gt=0)
    sample_rate_hz: float = Field(default=4e6, gt=0)
    horizon: int = Field(default=12, ge=1)
    input_weight: float = Field(default=1.0, gt=0)
    position_limit_m: float | None = Field(default=None, gt=0)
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


def _noise_options(lgm) -> dict:
    """(Q with the light on, Q once it is off) [m^2/s^3] of each decoherence channel alone."""
    recoil = lgm.model.recoil_force_psd_two_sided if lgm.model.setup.forces.photon_recoil else np.zeros(3)
    zero = np.zeros((6, 6))
    return {"gas": (lgm.gas_noise, lgm.gas_noise),
            "recoil": (velocity_noise(recoil, lgm.mass_kg), zero), "none": (zero, zero)}


def _stop_time(protocol: Protocol) -> float:
    """The time [s] the rotation reaches 0 for good (its last knot with Omega > 0, the next one)."""
    moving = np.nonzero(protocol.omega_rad_s > 0)[0]
    if not moving.size:
        return 0.0
    return float(protocol.times_s[min(moving[-1] + 1, protocol.times_s.size - 1)])


def _tweezer(model, p_saddle0, params) -> tuple[LoweredTweezer, np.ndarray]:
    """The lowered same-power tweezer from the saddle state, and its recoil PSD [N^2 s]."""
    tweezer = LoweredTweezer.from_saddle_state(
        p_saddle0, frequencies_rad_s=model.gaussian_tweezer_frequencies_rad_s, mass_kg=model.mass_kg,
        damping_rate_per_s=model.damping_rate_per_s, slew_limit_rad_s2=params.slew_limit_rad_s2,
        final_ratio=params.tweezer_final_ratio)
    recoil = (model.tweezer().recoil_force_psd_two_sided if model.setup.forces.photon_recoil
              else np.zeros(3))
    return tweezer, recoil


def _mpc_protocol(model, params: QuantumExpansionParams, ramp_duration_s: float):
    """The MPC protocol of ``expansion_mpc`` with its free expansion filling T exactly."""
    base = {key: getattr(params, key) for key in ExpansionParams.model_fields}
    options = params.mpc.model_dump(exclude={"enabled", "ramp_duration_s", "n_particles"})
    expansion = params.duration_s - ramp_duration_s - MPC_HOLD_S
    for _ in range(2):  # the ramp is snapped to the orientation: correct the expansion once
        if expansion <= 0:
            raise ConfigError(f"params.mpc.ramp_duration_s: got {ramp_duration_s!r}, expected "
                              f"less than duration_s - 1 us = {params.duration_s - MPC_HOLD_S:.6g} s")
        problem = mpc_problem(model, MpcParams(**base, **options, ramp_duration_s=ramp_duration_s,
                                               expansion_s=expansion))
        expansion += params.duration_s - problem[-1]
    return problem


@dataclass(frozen=True)
class _Method:
    """One expansion method: its protocol, prediction and Monte Carlo check."""

    name: str
    protocol: Protocol
    curves: Callable  # (times [s], (Q on, Q off), lit=False) -> CoherencePropagation
    check: Callable  # () -> verify dataset
    exact: Callable  # (gas=True, recoil=True) -> CoherenceFunction at T
    extra_attrs: dict = dataclasses.field(default_factory=dict)
    lit_check: Callable | None = None  # () -> verify dataset of the same knots with the light on


def _admissible(curves: CoherencePropagation, params, radius: float) -> bool:
    """Purity at T above the floor and the escape probability at T within the bound."""
    c = curves.covariances[-1]
    return bool(curves.purity()[-1] >= params.objective.purity_floor and transverse_escape_probability(
        c[0, 0], c[0, 1], c[1, 1], radius) <= params.objective.escape_probability_max)


def _open_method(name, result, lgm, p0, params, ctx, solve_time_s: float) -> _Method:
    """An optimised stopping protocol without feedback (switching, smooth ramp)."""
    pr = result.protocol

    def curves(times, noise=(None, None), lit=False):  # lit: the light on to T
        return protocol_coherence(lgm, dataclasses.replace(pr, light_off_s=None) if lit else pr,
                                  times, p0, noise=noise[0], noise_off=noise[1])

    def exact(gas=True, recoil=True):
        return protocol_exact_coherence(lgm, pr, p0, axis=LAB_AXES.index(params.axis),
                                        duration_s=params.duration_s, gas=gas, recoil=recoil)

    lit = dataclasses.replace(pr, light_off_s=None, label=f"{pr.label.split(', light off')[0]}, light on")
    return _Method(name, pr, curves=curves, exact=exact,
                   check=lambda: monte_carlo_check(lgm, pr, p0, params, ctx, name),
                   lit_check=None if pr.light_off_s is None else lambda: monte_carlo_check(
                       lgm, lit, p0, params, ctx, f"{name}_light_on"),
                   extra_attrs={"solver_status": result.status, "solver_iterations": result.iterations,
                                "solver_time_s": solve_time_s,
                                "solver_kkt_residual": result.kkt_residual})


def _mpc_method(model, lgm, p0, params, ctx) -> _Method:
    """The slow stop held by MPC: the ramp duration and light-off time (after the feedback window,
    or none) with the largest admissible coherence length at T (closed-loop prediction)."""
    radius = params.objective.linear_fraction * peak_separation_m(model)
    k = LAB_AXES.index(params.axis)
    best, best_xi, searched = None, -math.inf, {}
    for tau in params.mpc.ramp_duration_s:
        *_, with_fb, _, settings, total = _mpc_protocol(model, params, tau)
        fs = settings.sample_rate_hz
        closed = predict_closed_loop(lgm, with_fb, settings, p0, math.ceil(total * fs) + 1)
        fb_end = with_fb.feedback_windows_s[0][1]
        offs = [None] + (list(np.linspace(fb_end, params.duration_s, params.n_release)[:-1])
                         if params.release else [])
        for off in offs:
            pr = dataclasses.replace(with_fb, light_off_s=off)
            end = feedback_then_open_coherence(lgm, pr, closed, feedback_end_s=fb_end,
                                               sample_rate_hz=fs, times_s=[0.0, params.duration_s])
            xi = float(end.coherence_length_m()[-1, k])
            admissible = _admissible(end, params, radius)
            searched[tau] = max(searched.get(tau, -math.inf), xi if admissible else -math.inf)
            if best is None or (admissible and xi > best_xi):
                best, best_xi = (pr, closed, fb_end, settings), (xi if admissible else -math.inf)
    best, closed, fb_end, settings = best
    fs = settings.sample_rate_hz
    if best.light_off_s is not None:
        best = dataclasses.replace(best, label=f"{best.label}, light off at "
                                               f"{best.light_off_s * 1e6:.4g} us")
    n_mc = params.mpc.n_particles or params.n_particles
    window = {"feedback_end_s": fb_end, "sample_rate_hz": fs}
    controller = MpcController(lgm, best, settings, n_mc, p0)

    def predicted(ts):
        return feedback_then_open_coherence(lgm, best, closed, times_s=ts, **window).covariances

    def check():
        return monte_carlo_check(lgm, best, p0, params.model_copy(update={"n_particles": n_mc}), ctx,
                                 "mpc", predicted=predicted, controller=controller, sample_rate_hz=fs)

    def curves(times, noise=(None, None), lit=False):  # lit: the light on to T
        return feedback_then_open_coherence(
            lgm, dataclasses.replace(best, light_off_s=None) if lit else best, closed, times_s=times,
            noise_on=noise[0], noise_off=noise[1], **window)

    def exact(gas=True, recoil=True):
        return feedback_then_open_exact(lgm, best, closed, duration_s=params.duration_s, axis=k,
                                        gas=gas, recoil=recoil, **window)

    xi0 = float(feedback_then_open_coherence(lgm, best, closed, times_s=[0.0], **window)
                .coherence_length_m()[0, k])
    return _Method("mpc", best, curves=curves, exact=exact,
                   check=check, extra_attrs={"admissible": int(math.isfinite(best_xi)),
                                             "ramp_duration_s": float(best.times_s[1]),
                                             "searched_ramp_duration_s": list(searched),
                                             "searched_coherence_length_gain": [
                                                 v / xi0 for v in searched.values()],
                                             "controller": controller})


def _check_attrs(name: str, check) -> dict:
    """The Monte Carlo figures at T of a :func:`verify` dataset."""
    i_t = check.attrs["index_at_T"]
    return {f"{name}__simulated_position_std_m": check.simulated_std.isel(time=i_t).values.tolist(),
            f"{name}__mc_predicted_position_std_m": check.predicted_std.isel(time=i_t).values.tolist(),
            f"{name}__std_ratio_sigma": float(check.std_ratio_sigma.isel(time=i_t).max()),
            f"{name}__survival_fraction": check.attrs["survival_fraction"],
            f"{name}__linear_failure_time_s": check.attrs["linear_failure_time_s"],
            f"{name}__n_particles": check.attrs["n_particles"]}


def _curve_vars(name: str, curves, k: int) -> dict:
    dim = ("time",)
    return {f"{name}__coherence_length": (dim, curves.coherence_length_m()[:, k], {"units": "m"}),
            f"{name}__purity": (dim, curves.purity(), {"units": "1"}),
            f"{name}__predicted_position_std": (("time", "axis"), curves.position_std_m(),
                                                {"units": "m"})}


#: separations of the stored coherence functions, in units of their Gaussian part's xi
SEPARATION_RATIOS = np.linspace(0.0, 3.0, 41)


def _exact_vars(name: str, exact, gas_only, data: dict, attrs: dict) -> None:
    """The exact figures at T (gas as collisions): xi, purity, the coherence function; and xi with
    the gas alone (``gas_only``)."""
    data[f"{name}__coherence_function"] = (("separation_ratio",), exact.coherence, {"units": "1"})
    data[f"{name}__gaussian_part_coherence_function"] = (("separation_ratio",),
                                                         exact.gaussian_coherence, {"units": "1"})
    attrs.update({f"{name}__exact_coherence_length_m": exact.coherence_length_m,
                  f"{name}__exact_purity_final": exact.purity,
                  f"{name}__exact_purity_sigma": exact.purity_sigma,
                  f"{name}__gaussian_part_coherence_length_m": exact.gaussian_coherence_length_m,
                  f"{name}__exact_coherence_length_gas_only_m": gas_only.coherence_length_m})


def _nan_if_none(value):
    return math.nan if value is None else float(value)


def compute(model, params: QuantumExpansionParams, ctx) -> xr.Dataset:
    """Protocols, their quantum figures (with the decoherence split and the light on), baselines."""
    lgm, setup, oc = setup_problem(model, params)
    k = LAB_AXES.index(params.axis)
    p0 = setup.covariance0
    state0 = GaussianState.from_lab(p0, theta_rad=params.theta0_rad, omega_rad_s=setup.omega0_rad_s,
                                    mass_kg=lgm.mass_kg)
    occupations0 = state0.occupations(normal_modes(model, setup.omega0_rad_s))
    levels = [r * oc for r in params.warm_start_levels_omega_ratio]
    levels[0] = setup.omega0_rad_s
    started = time.perf_counter()
    switching = optimal_switching(lgm, setup, levels, release=params.release,
                                  grid_points=params.switching_grid_points,
                                  starts=params.switching_starts, max_iter=params.switching_max_iter)
    switching_time = time.perf_counter() - started
    ramp, ramp_time = study_ramp(lgm, setup, params, switching.protocol)
    times = np.linspace(0.0, params.duration_s, params.n_times)
    noises = _noise_options(lgm)
    radius = params.objective.linear_fraction * peak_separation_m(model)
    data, attrs = {}, {"axis": params.axis, "omega_c_rad_s": oc,
                       "initial_occupations": occupations0.tolist(),
                       "initial_purity": state0.purity(), "purity_floor": params.objective.purity_floor,
                       "objective_quantity": params.objective.quantity}
    methods = [_open_method("switching", switching, lgm, p0, params, ctx, switching_time),
               _open_method("smooth", ramp, lgm, p0, params, ctx, ramp_time)]
    if params.mpc.enabled:
        methods.append(_mpc_method(model, lgm, p0, params, ctx))
    attrs["protocols"] = ",".join(m.name for m in methods)
    for m in methods:
        name, pr = m.name, m.protocol
        curves = m.curves(times)
        data.update(_curve_vars(name, curves, k))
        data[f"{name}__knot_time"] = ((f"{name}__knot",), pr.times_s, {"units": "s"})
        data[f"{name}__knot_omega"] = ((f"{name}__knot",), pr.omega_rad_s, {"units": "rad/s"})
        xi_t = float(curves.coherence_length_m()[-1, k])
        c_t = curves.covariances[-1]
        attrs[f"{name}__label"] = pr.label
        attrs[f"{name}__escape_probability"] = float(transverse_escape_probability(
            c_t[0, 0], c_t[0, 1], c_t[1, 1], radius))
        attrs[f"{name}__light_off_s"] = _nan_if_none(pr.light_off_s)
        attrs[f"{name}__stop_time_s"] = _stop_time(pr)
        for noise_name in NOISES:
            only = m.curves(np.array([0.0, params.duration_s]), noises[noise_name])
            attrs[f"{name}__coherence_length_{noise_name}_only_m"] = float(
                only.coherence_length_m()[-1, k])
        _exact_vars(name, m.exact(), m.exact(recoil=False), data, attrs)
        attrs[f"{name}__decoherence_factor"] = (attrs[f"{name}__exact_coherence_length_m"]
                                                / attrs[f"{name}__coherence_length_none_only_m"])
        attrs[f"{name}__gaussian_decoherence_factor"] = (
            xi_t / attrs[f"{name}__coherence_length_none_only_m"])
        lit_curves = m.curves(np.array([0.0, params.duration_s]), lit=True)
        xi_lit = lit_curves.coherence_length_m()[:, k]
        attrs[f"{name}__light_on_coherence_length_gain"] = float(xi_lit[-1] / xi_lit[0])
        attrs[f"{name}__light_on_purity_final"] = float(lit_curves.purity()[-1])
        check = m.check()
        attrs.update(_check_attrs(name, check))
        if m.lit_check is not None:  # where the light-on expansion leaves the linear region
            attrs.update(_check_attrs(f"{name}_light_on", m.lit_check()))
        for key, value in m.extra_attrs.items():
            if key == "controller":
                attrs[f"{name}__active_force_fraction"] = float(value.active_force_fraction)
            else:
                attrs[f"{name}__{key}"] = value
    free = {"mass_kg": lgm.mass_kg, "damping_rate_per_s": model.damping_rate_per_s}
    data.update(_curve_vars("free", free_expansion(times, p0, gas_noise=lgm.gas_noise, **free), k))
    tweezer, tw_recoil = _tweezer(model, p0, params)
    tw_gas = model.gas_force_psd_two_sided
    data.update(_curve_vars("tweezer", tweezer.coherence(times, gas_psd_N2_s=tw_gas,
                                                         recoil_psd_N2_s=tw_recoil), k))
    gas_function, T = gas_decoherence_of(model), params.duration_s
    free_exact = free_expansion_exact(T, p0, decoherence=gas_function, axis=k, **free)
    _exact_vars("free", free_exact, free_exact, data, attrs)  # no recoil: gas only is the same
    _exact_vars("tweezer", *(tweezer.exact_coherence(T, recoil_psd_N2_s=r, decoherence=gas_function, axis=k)
                             for r in (tw_recoil, np.zeros(3))), data, attrs)
    attrs.update({"tweezer__tweezer_frequencies_hz": (tweezer.frequencies_rad_s / (2 * math.pi)).tolist(),
                  "tweezer__tweezer_ramp_time_s": tweezer.ramp_time_s,
                  "tweezer__tweezer_initial_occupation": tweezer.initial_occupation.tolist()})
    end = np.array([0.0, T])  # the baselines' decoherence split, as the protocols'
    for noise_name, (gas, recoil) in zip(NOISES, ((True, False), (False, True), (False, False)),
                                         strict=True):
        attrs[f"tweezer__coherence_length_{noise_name}_only_m"] = float(tweezer.coherence(
            end, gas_psd_N2_s=tw_gas * gas, recoil_psd_N2_s=tw_recoil * recoil).coherence_length_m()[-1, k])
        attrs[f"free__coherence_length_{noise_name}_only_m"] = float(free_expansion(
            end, p0, gas_noise=lgm.gas_noise * gas, **free).coherence_length_m()[-1, k])
    ds = xr.Dataset(data, coords={"time": ("time", times, {"units": "s"}),
                                  "axis": ("axis", list(LAB_AXES), {"units": "1"}),
                                  "separation_ratio": ("separation_ratio", SEPARATION_RATIOS, {
                                      "units": "1", "long_name": "separation / Gaussian-part xi"})})
    for v in ds.coords:
        ds[v].attrs.setdefault("units", "1")
    ds.attrs = attrs
    return ds


def _gain(ds, name):
    """xi(T) / xi(0) with the gas as collisions (exact at T)."""
    return ds.attrs[f"{name}__exact_coherence_length_m"] / float(ds[f"{name}__coherence_length"][0])


def _gaussian_gain(ds, name):
    """xi(T) / xi(0) of the Gaussian propagation (the gas noise quadratic)."""
    xi = ds[f"{name}__coherence_length"].values
    return float(xi[-1] / xi[0])


def _none_if_nan(value):
    return None if value is None or (isinstance(value, float) and math.isnan(value)) else value


def _check_summary(at: dict, key: str) -> dict:
    """The Monte Carlo figures at T of check ``key`` (empty when it was not run)."""
    if f"{key}__survival_fraction" not in at:
        return {}
    return {"simulated_position_std_m": dict(zip(LAB_AXES, at[f"{key}__simulated_position_std_m"],
                                                 strict=True)),
            "mc_predicted_position_std_m": dict(zip(LAB_AXES, at[f"{key}__mc_predicted_position_std_m"],
                                                    strict=True)),
            "simulated_std_ratio_sigma": at[f"{key}__std_ratio_sigma"],
            "survival_fraction": at[f"{key}__survival_fraction"],
            "linear_failure_time_s": at[f"{key}__linear_failure_time_s"]}


def _decoherence_summary(at: dict, name: str) -> dict:
    """xi at T [m] with each channel alone: the gas as collisions (``gas_only_m``) and quadratic."""
    return {"gas_only_m": at[f"{name}__exact_coherence_length_gas_only_m"],
            "gaussian_gas_only_m": at[f"{name}__coherence_length_gas_only_m"],
            "recoil_only_m": at[f"{name}__coherence_length_recoil_only_m"],
            "none_only_m": at[f"{name}__coherence_length_none_only_m"]}


def summarize(ds: xr.Dataset) -> dict:
    """The protocol with the largest coherence gain at top level, every protocol and baseline below."""
    at = ds.attrs
    per = {}
    names = at["protocols"].split(",")
    for name in names:
        xi = ds[f"{name}__coherence_length"].values
        solver = {key: at[f"{name}__{key}"] for key in (
            "solver_status", "solver_iterations", "solver_time_s", "solver_kkt_residual",
            "admissible", "ramp_duration_s", "searched_ramp_duration_s",
            "searched_coherence_length_gain", "active_force_fraction") if f"{name}__{key}" in at}
        per[name] = {
            "label": at[f"{name}__label"],
            "coherence_length_m": {"initial": float(xi[0]),
                                   "final": at[f"{name}__exact_coherence_length_m"],
                                   "gaussian_final": float(xi[-1])},
            "coherence_length_gain": _gain(ds, name),
            "gaussian_coherence_length_gain": _gaussian_gain(ds, name),
            "purity_final": at[f"{name}__exact_purity_final"],
            "purity_final_sigma": at[f"{name}__exact_purity_sigma"],
            "gaussian_purity_final": float(ds[f"{name}__purity"].values[-1]),
            "light_off_s": _none_if_nan(at[f"{name}__light_off_s"]),
            "stop_time_s": at[f"{name}__stop_time_s"],
            "light_on": {"coherence_length_gain": at[f"{name}__light_on_coherence_length_gain"],
                         "purity_final": at[f"{name}__light_on_purity_final"],
                         **_check_summary(at, f"{name}_light_on")},
            "decoherence": _decoherence_summary(at, name)
            | {"factor": at[f"{name}__decoherence_factor"],
               "gaussian_factor": at[f"{name}__gaussian_decoherence_factor"]},
            "predicted_position_std_m": dict(zip(LAB_AXES, ds[f"{name}__predicted_position_std"]
                                                 .values[-1].tolist(), strict=True)),
            "simulated_position_std_m": dict(zip(LAB_AXES, at[f"{name}__simulated_position_std_m"],
                                                 strict=True)),
            "simulated_std_ratio_sigma": at[f"{name}__std_ratio_sigma"],
            "survival_fraction": at[f"{name}__survival_fraction"],
            "linear_failure_time_s": at[f"{name}__linear_failure_time_s"],
            "escape_probability": at[f"{name}__escape_probability"],
            "n_particles": at[f"{name}__n_particles"],
            **solver,
        }
    main = max(names, key=lambda n: per[n]["coherence_length_gain"])
    return {**per[main], "main_protocol": main, "protocols": per,
            "axis": at["axis"], "purity_floor": at["purity_floor"],
            "objective_quantity": at["objective_quantity"],
            "free_expansion_coherence_gain": _gain(ds, "free"),
            "free_expansion_gaussian_coherence_gain": _gaussian_gain(ds, "free"),
            "tweezer_coherence_gain": _gain(ds, "tweezer"),
            "tweezer_gaussian_coherence_gain": _gaussian_gain(ds, "tweezer"),
            "free_expansion_purity_final": at["free__exact_purity_final"],
            "free_expansion_gaussian_purity_final": float(ds["free__purity"].values[-1]),
            "free_expansion_decoherence": _decoherence_summary(at, "free"),
            "tweezer_purity_final": at["tweezer__exact_purity_final"],
            "tweezer_gaussian_purity_final": float(ds["tweezer__purity"].values[-1]),
            "tweezer": {k.split("__", 1)[1]: v for k, v in at.items() if k.startswith("tweezer__")},
            "initial_occupations": dict(zip(MODE_NAMES, at["initial_occupations"], strict=True)),
            "initial_purity": at["initial_purity"],
            "omega_c_rad_s": at["omega_c_rad_s"]}


def plot(ds: xr.Dataset) -> Figures:
    """``quantum_expansion``: the protocols (light-off dotted), coherence length and purity."""
    fig, axes = new_figure(figsize=(17, 4), nrows=1, ncols=4)
    t = ds.time.values * 1e6
    oc = ds.attrs["omega_c_rad_s"]
    names = ds.attrs["protocols"].split(",")
    for i, name in enumerate((*names, *BASELINES)):
        c = f"C{i}"
        if name in names:
            axes[0].plot(ds[f"{name}__knot_time"] * 1e6, ds[f"{name}__knot_omega"] / oc, color=c,
                         label=math_label(ds.attrs[f"{name}__label"]))
            off = ds.attrs[f"{name}__light_off_s"]
            if not math.isnan(off):
                for ax in axes:
                    ax.axvline(off * 1e6, color=c, ls=":", lw=1)
        xi = ds[f"{name}__coherence_length"].values
        axes[1].semilogy(t, xi / xi[0], color=c, label=name)
        axes[2].semilogy(t, ds[f"{name}__purity"], color=c, label=name)
        xi_g = ds.attrs[f"{name}__gaussian_part_coherence_length_m"]
        delta = ds.separation_ratio.values * xi_g * 1e12
        axes[3].plot(delta, ds[f"{name}__coherence_function"], color=c, label=name)
        axes[3].plot(delta, np.exp(-(delta / (ds[f"{name}__coherence_length"].values[-1] * 1e12)) ** 2),
                     color=c, ls="--", lw=1)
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
