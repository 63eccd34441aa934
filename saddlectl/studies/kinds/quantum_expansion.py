"""Study kind ``quantum_expansion``: state expansion in quantum units, against the alternatives.

From the feedback-cooled state of the rotating saddle (the LTI LQG closed loop, switched off at
t = 0; its normal-mode occupations are reported), the expansion protocols stop the rotation so
that the state expands along a lab axis on the inverted potential:

* ``switching``: optimal switching through the warm-start levels (:func:`optimal_switching`);
* ``smooth``: the optimal ramp warm-started from it (:func:`optimal_ramp`).

Both are optimised for the spread objective of :class:`ExpansionObjective` (escape bound and final
orientation included) and judged here in quantum units: the coherence length xi along the axis
and the purity of the three-axis state, propagated without cancellation by
:func:`saddlectl.protocols.coherence.propagate_coherence`. At equal T they are compared with

* free expansion: the light switched off at t = 0 (gas damping and gas noise only), where xi
  grows linearly in t once t exceeds the inverse frequency;
* a Gaussian tweezer of the same power whose frequencies are lowered as fast as the slew allows
  (dw/dt = slew) to ``tweezer_final_ratio`` of their initial values and held, starting with the
  saddle state's reduced purity on each axis (recoil noise scaled with the power, ~w^2).

Release: for each open protocol (switching, smooth) the light-off time in [stop, T] with the
largest xi(T) (purity floor and escape bound at T) gives the released protocol, the same knots
with ``light_off_s`` (:class:`~saddlectl.protocols.protocol.Protocol`): free flight from then on,
gas damping and gas noise only; its xi and purity come from :func:`propagate_coherence` with the
light-off as a break.

Decoherence: each protocol's xi at T is recomputed with the gas noise only, the recoil only and
no noise; the ratios say which limits it. Non-linearity: every protocol, and the released protocol
of each open method when a release is admissible (check ``<name>_release``, waveform
``waveform_<name>_release.csv``: the simulator switches the light off too), runs on the nonlinear
simulator from Gaussian samples of the initial covariance (the Wigner function of a Gaussian state
is the Gaussian of its symmetrised covariance) and the simulated position spread is compared with
the prediction (``linear_failure_time_s``: where they part, :func:`saddlectl.protocols.monte_carlo.verify`;
a released protocol's prediction is :meth:`~saddlectl.protocols.gaussian.LinearGaussianModel.propagate`,
which flies freely after the light-off).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import scipy.constants as sc
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field

from saddlectl.control.mpc import MpcController, predict_closed_loop
from saddlectl.errors import ConfigError
from saddlectl.physics.setup_noise import force_noise_psd, recoil_force_psd
from saddlectl.protocols.coherence import (
    CoherencePropagation,
    axis_occupations,
    free_jacobian,
    lowered_frequency_ratio,
    oscillator_jacobian,
    propagate_coherence,
    velocity_noise,
)
from saddlectl.protocols.gaussian import peak_separation_m, transverse_escape_probability
from saddlectl.protocols.optimal import optimal_ramp, optimal_switching
from saddlectl.protocols.protocol import Protocol
from saddlectl.quantum.gaussian_states import LAB_AXES, GaussianState
from saddlectl.quantum.normal_modes import MODE_NAMES, normal_modes
from saddlectl.simulator.plant import gaussian_tweezer_frequencies
from saddlectl.studies.figures import save_figure
from saddlectl.studies.kinds.expansion import (
    ExpansionParams,
    MpcParams,
    RampParams,
    monte_carlo_check,
    mpc_problem,
    setup_problem,
)
from saddlectl.studies.kinds.ground_state import tweezer_model
from saddlectl.studies.registry import StudyKind, register

BASELINES = ("free", "tweezer")
NOISES = ("gas", "recoil", "none")


class MpcOptions(BaseModel):
    """The MPC method: a slow stop held by LTV MPC, released for the rest of T (``expansion_mpc``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    enabled: bool = True
    ramp_duration_s: float = Field(default=8e-6, gt=0,
                                   description="linear ramp omega0 -> 0 (snapped to the orientation)")
    force_limit_N: float = Field(default=2e-15, gt=0)
    sample_rate_hz: float = Field(default=4e6, gt=0)
    horizon: int = Field(default=12, ge=1)
    input_weight: float = Field(default=1.0, gt=0)
    position_limit_m: float | None = Field(default=None, gt=0)


class QuantumExpansionParams(RampParams):
    """Parameters of ``quantum_expansion``: those of ``expansion_ramp`` and the comparisons."""

    axis: Literal["x", "y"] = Field(default="x", description="lab axis of the expansion")
    tweezer_final_ratio: float = Field(default=0.2, gt=0, le=1,
                                       description="tweezer frequency at the end / at the start")
    n_times: int = Field(default=121, ge=3, description="times of the predicted curves on [0, T]")
    n_release: int = Field(default=24, ge=2, description="release times tried between the stop and T")
    purity_floor: float = Field(default=0.0, ge=0, lt=1,
                                description="least purity of the three-axis state at T for a release")
    mpc: MpcOptions = MpcOptions()


def _check_params(params: QuantumExpansionParams, setup_data: dict) -> None:
    direction = params.objective.direction_rad
    expected = 0.0 if params.axis == "x" else math.pi / 2
    if abs(math.remainder(direction - expected, math.pi)) > 1e-12:
        raise ConfigError(f"params.objective.direction_rad: got {direction!r}, expected {expected:.6g} "
                          f"(the direction of params.axis = {params.axis!r})")


def _released(protocol: Protocol, release_s: float) -> Protocol:
    """The same knots with the light switched off at ``release_s`` [s]."""
    return dataclasses.replace(protocol, light_off_s=float(release_s),
                               label=f"{protocol.label}, light off at {release_s * 1e6:.4g} us")


def _saddle_curves(lgm, protocol, p0, times, noise):
    """The protocol's prediction with light-on noise Q ``noise``; a released protocol
    (``light_off_s``) flies freely from then on (free Jacobian, gas noise only)."""
    fastest = 2 * float(np.max(protocol.omega_rad_s)) + lgm.series.rate_scale_rad_s
    off = protocol.light_off_s
    if off is None:
        return propagate_coherence(lambda t: lgm.A(protocol.theta(t)), times, p0,
                                   mass_kg=lgm.mass_kg, noise=noise, fastest_rate_rad_s=fastest)
    free = free_jacobian(lgm.model.damping_rate_per_s)
    return propagate_coherence(
        lambda t: lgm.A(protocol.theta(t)) if t < off else free, times, p0,
        mass_kg=lgm.mass_kg, noise=lambda t: noise if t < off else lgm.gas_noise,
        fastest_rate_rad_s=fastest, breaks_s=[off])


def _best_release(lgm, protocol, p0, params, k: int):
    """Release time in [stop, T] with the largest xi(T), its purity at T >= ``purity_floor`` and
    the escape probability at T within the bound (light off once Omega has reached 0).

    Returns (release time or NaN when no grid point is admissible, stop time) [s]; without an
    admissible release the study reports the light-on curves as the release (``admissible``).
    """
    moving = np.nonzero(protocol.omega_rad_s > 0)[0]
    stop = float(protocol.times_s[min(moving[-1] + 1, protocol.times_s.size - 1)]) if moving.size else 0.0
    radius = params.objective.linear_fraction * peak_separation_m(lgm.model)
    best, best_xi = math.nan, -math.inf
    for t_off in np.linspace(stop, params.duration_s, params.n_release):
        end = _saddle_curves(lgm, _released(protocol, t_off), p0, [0.0, params.duration_s],
                             lgm.noise)
        c = end.covariances[-1]
        admissible = (end.purity()[-1] >= params.purity_floor and transverse_escape_probability(
            c[0, 0], c[0, 1], c[1, 1], radius) <= params.objective.escape_probability_max)
        if admissible and end.coherence_length_m()[-1, k] > best_xi:
            best, best_xi = float(t_off), float(end.coherence_length_m()[-1, k])
    return best, stop


def _noise_options(lgm):
    recoil = recoil_force_psd(lgm.model) if lgm.model.setup.forces.photon_recoil else np.zeros(3)
    return {"gas": lgm.gas_noise, "recoil": velocity_noise(recoil, lgm.mass_kg),
            "none": np.zeros((6, 6))}


def _tweezer_curves(model, p_saddle0, params, times):
    """The tweezer baseline: thermal start with the saddle's per-axis purity, frequencies lowered."""
    tweezer = tweezer_model(model)
    w0 = np.asarray(gaussian_tweezer_frequencies(model), float)
    m, gamma = model.mass_kg, model.damping_rate_per_s
    gas = force_noise_psd(model, recoil=False)
    recoil = recoil_force_psd(tweezer) if model.setup.forces.photon_recoil else np.zeros(3)
    rate = params.slew_limit_rad_s2 / float(np.max(w0))  # the fastest axis sets the ramp

    def ratio(t):
        return float(lowered_frequency_ratio(t, final_ratio=params.tweezer_final_ratio, rate_per_s=rate))

    occupation = axis_occupations(p_saddle0, mass_kg=m)  # the same reduced purity per axis
    p0 = np.diag(np.concatenate([(2 * occupation + 1) * sc.hbar / (2 * m * w0),
                                 (2 * occupation + 1) * sc.hbar * w0 / (2 * m)]))
    curves = propagate_coherence(
        lambda t: oscillator_jacobian(w0 * ratio(t), gamma), times, p0, mass_kg=m,
        noise=lambda t: velocity_noise(gas + recoil * ratio(t) ** 2, m),
        fastest_rate_rad_s=float(np.max(w0)))
    return curves, {"tweezer_frequencies_hz": (w0 / (2 * math.pi)).tolist(),
                    "tweezer_ramp_time_s": (1 - params.tweezer_final_ratio) / rate,
                    "tweezer_initial_occupation": occupation.tolist()}


def _free_curves(lgm, p0, times):
    m, gamma = lgm.mass_kg, lgm.model.damping_rate_per_s
    return propagate_coherence(lambda t: free_jacobian(gamma), times, p0, mass_kg=m,
                               noise=lgm.gas_noise,
                               fastest_rate_rad_s=1.0 / max(float(times[-1]), 1e-12))


def _mpc_protocol(model, params: QuantumExpansionParams):
    """The MPC protocol of ``expansion_mpc`` with its free expansion filling T exactly."""
    base = {key: getattr(params, key) for key in ExpansionParams.model_fields}
    options = params.mpc.model_dump(exclude={"enabled"})
    hold = 1e-6  # mpc_problem holds the MPC for 1 us after Omega reaches 0
    expansion = params.duration_s - options["ramp_duration_s"] - hold
    for _ in range(2):  # the ramp is snapped to the orientation: correct the expansion once
        if expansion <= 0:
            raise ConfigError(f"params.mpc.ramp_duration_s: got {options['ramp_duration_s']!r}, expected "
                              f"less than duration_s - 1 us = {params.duration_s - hold:.6g} s")
        problem = mpc_problem(model, MpcParams(**base, **options, expansion_s=expansion))
        expansion += params.duration_s - problem[-1]
    return problem


def _mpc_curves(lgm, protocol, closed, release_s: float, fs: float, times, noise):
    """MPC closed loop up to the release (compact), then the open saddle from that state."""
    k_rel = round(release_s * fs)
    t_rel = k_rel / fs  # the sample at (or next to) the release: the closed loop's last state
    before = times[times <= t_rel]
    head = CoherencePropagation.from_covariances(before, closed[np.rint(before * fs).astype(int)],
                                                 mass_kg=lgm.mass_kg)
    after_t = np.r_[0.0, times[times > t_rel] - t_rel]
    tail = propagate_coherence(lambda s: lgm.A(protocol.theta(t_rel + s)), after_t, closed[k_rel],
                               mass_kg=lgm.mass_kg, noise=noise,
                               fastest_rate_rad_s=lgm.series.rate_scale_rad_s)
    return CoherencePropagation(
        np.asarray(times, float), np.concatenate([head.covariances, tail.covariances[1:]]),
        np.concatenate([head.marginal_determinants, tail.marginal_determinants[1:]]),
        np.concatenate([head.log_determinant, tail.log_determinant[1:]]), lgm.mass_kg)


@dataclass(frozen=True)
class _Method:
    """One expansion method: its protocol, prediction, release search and Monte Carlo check."""

    name: str
    protocol: Protocol
    escape_probability: float
    curves: Callable  # (times [s], noise Q) -> CoherencePropagation
    release: Callable  # () -> (release time or NaN, stop time) [s]
    check: Callable  # () -> verify dataset
    extra_attrs: Callable = dict
    release_check: Callable = lambda release_s: None  # release time -> verify dataset or None


def _open_method(name, protocol, escape_probability, lgm, p0, params, ctx) -> _Method:
    """A stopping protocol without feedback (switching, smooth ramp)."""
    return _Method(name, protocol, escape_probability,
                   curves=lambda times, noise: _saddle_curves(lgm, protocol, p0, times, noise),
                   release=lambda: _best_release(lgm, protocol, p0, params,
                                                 LAB_AXES.index(params.axis)),
                   check=lambda: monte_carlo_check(lgm, protocol, p0, params, ctx, name),
                   release_check=lambda release_s: monte_carlo_check(
                       lgm, _released(protocol, release_s), p0, params, ctx, f"{name}_release"))


def _mpc_method(model, lgm, p0, params, ctx) -> _Method:
    """The slow stop held by MPC: predicted by the unconstrained closed loop up to the release, then
    by the open saddle from that (still compact) state; no light-off release is searched."""
    *_, with_fb, _, settings, total = _mpc_protocol(model, params)
    fs = settings.sample_rate_hz
    closed = predict_closed_loop(lgm, with_fb, settings, p0, math.ceil(total * fs) + 1)
    release_s = with_fb.feedback_windows_s[0][1]
    c_t = closed[min(round(params.duration_s * fs), closed.shape[0] - 1)]
    radius = params.objective.linear_fraction * peak_separation_m(model)
    escape = float(transverse_escape_probability(c_t[0, 0], c_t[0, 1], c_t[1, 1], radius))
    n_mc = min(params.n_particles, 12) if ctx.smoke else params.n_particles
    controller = MpcController(lgm, with_fb, settings, n_mc, p0)

    def predicted(ts):
        return closed[np.clip(np.rint(np.asarray(ts) * fs).astype(int), 0, closed.shape[0] - 1)]

    return _Method(
        "mpc", with_fb, escape,
        curves=lambda times, noise: _mpc_curves(lgm, with_fb, closed, release_s, fs, times, noise),
        release=lambda: (math.nan, release_s),
        check=lambda: monte_carlo_check(lgm, with_fb, p0, params.model_copy(update={"n_particles": n_mc}),
                                        ctx, "mpc", predicted=predicted, controller=controller,
                                        sample_rate_hz=fs),
        extra_attrs=lambda: {"active_force_fraction": float(controller.active_force_fraction)})


def _check_attrs(name: str, check) -> dict:
    """The Monte Carlo figures at T of a :func:`verify` dataset (NaN without a check)."""
    if check is None:
        nan3 = [math.nan] * 3
        return {f"{name}__simulated_position_std_m": nan3, f"{name}__mc_predicted_position_std_m": nan3,
                f"{name}__std_ratio_sigma": math.nan, f"{name}__survival_fraction": math.nan,
                f"{name}__linear_failure_time_s": math.nan}
    i_t = check.attrs["index_at_T"]
    return {f"{name}__simulated_position_std_m": check.simulated_std.isel(time=i_t).values.tolist(),
            f"{name}__mc_predicted_position_std_m": check.predicted_std.isel(time=i_t).values.tolist(),
            f"{name}__std_ratio_sigma": float(check.std_ratio_sigma.isel(time=i_t).max()),
            f"{name}__survival_fraction": check.attrs["survival_fraction"],
            f"{name}__linear_failure_time_s": check.attrs["linear_failure_time_s"]}


def _curve_vars(name: str, curves, k: int) -> dict:
    dim = ("time",)
    return {f"{name}__coherence_length": (dim, curves.coherence_length_m()[:, k], {"units": "m"}),
            f"{name}__purity": (dim, curves.purity(), {"units": "1"}),
            f"{name}__predicted_position_std": (("time", "axis"), curves.position_std_m(),
                                                {"units": "m"})}


def compute(model, params: QuantumExpansionParams, ctx) -> xr.Dataset:
    """Protocols, their quantum figures (with the decoherence split and the release), baselines."""
    lgm, setup, oc = setup_problem(model, params)
    k = LAB_AXES.index(params.axis)
    p0 = setup.covariance0
    state0 = GaussianState.from_lab(p0, theta_rad=params.theta0_rad, omega_rad_s=setup.omega0_rad_s,
                                    mass_kg=lgm.mass_kg)
    occupations0 = state0.occupations(normal_modes(model, setup.omega0_rad_s))
    levels = [r * oc for r in params.warm_start_levels_omega_ratio]
    levels[0] = setup.omega0_rad_s
    started = time.perf_counter()
    switching = optimal_switching(lgm, setup, levels, grid_points=6 if ctx.smoke else 12,
                                  starts=1 if ctx.smoke else 4, max_iter=10 if ctx.smoke else 200)
    ramp = optimal_ramp(lgm, setup, intervals=6 if ctx.smoke else params.intervals,
                        initial=switching.protocol, smoothing_weight=params.smoothing_weight,
                        max_iter=5 if ctx.smoke else params.max_iter, rk4_step=params.rk4_step,
                        exact_hessian=params.exact_hessian)
    solve_time = time.perf_counter() - started
    times = np.linspace(0.0, params.duration_s, params.n_times)
    noises = _noise_options(lgm)
    full_noise = lgm.noise
    data, attrs = {}, {"axis": params.axis, "omega_c_rad_s": oc,
                       "initial_occupations": occupations0.tolist(),
                       "initial_purity": state0.purity(),
                       "solver_status": ramp.status, "solver_iterations": ramp.iterations,
                       "solver_time_s": solve_time, "switching_solver_status": switching.status}
    methods = [_open_method(name, result.protocol, result.metrics["escape_probability"], lgm, p0,
                            params, ctx) for name, result in (("switching", switching), ("smooth", ramp))]
    if params.mpc.enabled:
        methods.append(_mpc_method(model, lgm, p0, params, ctx))
    attrs["protocols"] = ",".join(m.name for m in methods)
    for m in methods:
        name, pr = m.name, m.protocol
        curves = m.curves(times, full_noise)
        data.update(_curve_vars(name, curves, k))
        data[f"{name}__knot_time"] = ((f"{name}__knot",), pr.times_s, {"units": "s"})
        data[f"{name}__knot_omega"] = ((f"{name}__knot",), pr.omega_rad_s, {"units": "rad/s"})
        xi_t = float(curves.coherence_length_m()[-1, k])
        attrs[f"{name}__label"] = pr.label
        attrs[f"{name}__escape_probability"] = m.escape_probability
        for noise_name in NOISES:
            only = m.curves(np.array([0.0, params.duration_s]), noises[noise_name])
            attrs[f"{name}__coherence_length_{noise_name}_only_m"] = float(
                only.coherence_length_m()[-1, k])
        attrs[f"{name}__decoherence_factor"] = xi_t / attrs[f"{name}__coherence_length_none_only_m"]
        release, stop = m.release()
        # no admissible release time (purity floor or escape bound): the light stays on
        released = curves if math.isnan(release) else _saddle_curves(
            lgm, _released(pr, release), p0, times, full_noise)
        data.update(_curve_vars(f"{name}_release", released, k))
        attrs[f"{name}_release__time_s"] = release
        attrs[f"{name}__stop_time_s"] = stop
        check = m.check()
        attrs.update({f"{name}__{key}": v for key, v in m.extra_attrs().items()})
        attrs.update(_check_attrs(name, check))
        attrs[f"{name}__n_particles"] = check.attrs["n_particles"]
        # the released protocol on the simulator (the light off there too), when there is one
        attrs.update(_check_attrs(f"{name}_release",
                                  None if math.isnan(release) else m.release_check(release)))
    free = _free_curves(lgm, p0, times)
    data.update(_curve_vars("free", free, k))
    tweezer, tweezer_attrs = _tweezer_curves(model, p0, params, times)
    data.update(_curve_vars("tweezer", tweezer, k))
    attrs.update({f"tweezer__{key}": v for key, v in tweezer_attrs.items()})
    ds = xr.Dataset(data, coords={"time": ("time", times, {"units": "s"}),
                                  "axis": ("axis", list(LAB_AXES), {"units": "1"})})
    for v in ds.coords:
        ds[v].attrs.setdefault("units", "1")
    ds.attrs = attrs
    return ds


def _gain(ds, name):
    xi = ds[f"{name}__coherence_length"].values
    return float(xi[-1] / xi[0])


def _release_check_summary(at: dict, key: str) -> dict:
    """The released protocol's Monte Carlo figures at T (NaN when none was simulated)."""
    return {"simulated_position_std_m": dict(zip(LAB_AXES, at[f"{key}__simulated_position_std_m"],
                                                 strict=True)),
            "predicted_position_std_m": dict(zip(LAB_AXES, at[f"{key}__mc_predicted_position_std_m"],
                                                 strict=True)),
            "simulated_std_ratio_sigma": at[f"{key}__std_ratio_sigma"],
            "survival_fraction": at[f"{key}__survival_fraction"],
            "linear_failure_time_s": at[f"{key}__linear_failure_time_s"]}


def summarize(ds: xr.Dataset) -> dict:
    """The protocol with the larger coherence gain at top level, every protocol and baseline below."""
    at = ds.attrs
    per = {}
    names = at["protocols"].split(",")
    for name in names:
        xi = ds[f"{name}__coherence_length"].values
        per[name] = {
            "label": at[f"{name}__label"],
            "coherence_length_m": {"initial": float(xi[0]), "final": float(xi[-1])},
            "coherence_length_gain": _gain(ds, name),
            "purity_final": float(ds[f"{name}__purity"].values[-1]),
            "decoherence": {f"{n}_only_m": at[f"{name}__coherence_length_{n}_only_m"] for n in NOISES}
            | {"factor": at[f"{name}__decoherence_factor"]},
            "predicted_position_std_m": dict(zip(LAB_AXES, ds[f"{name}__predicted_position_std"]
                                                 .values[-1].tolist(), strict=True)),
            "simulated_position_std_m": dict(zip(LAB_AXES, at[f"{name}__simulated_position_std_m"],
                                                 strict=True)),
            "simulated_std_ratio_sigma": at[f"{name}__std_ratio_sigma"],
            "survival_fraction": at[f"{name}__survival_fraction"],
            "linear_failure_time_s": at[f"{name}__linear_failure_time_s"],
            "escape_probability": at[f"{name}__escape_probability"],
            "release": {"time_s": at[f"{name}_release__time_s"], "stop_time_s": at[f"{name}__stop_time_s"],
                        "admissible": not math.isnan(at[f"{name}_release__time_s"]),
                        "coherence_length_gain": _gain(ds, f"{name}_release"),
                        "purity_final": float(ds[f"{name}_release__purity"].values[-1]),
                        "position_std_m": float(ds[f"{name}_release__predicted_position_std"]
                                                .values[-1, LAB_AXES.index(at["axis"])]),
                        **_release_check_summary(at, f"{name}_release")},
        }
    main = max(names, key=lambda n: per[n]["coherence_length_gain"])
    return {**per[main], "main_protocol": main, "protocols": per,
            "axis": at["axis"],
            "free_expansion_coherence_gain": _gain(ds, "free"),
            "tweezer_coherence_gain": _gain(ds, "tweezer"),
            "free_expansion_purity_final": float(ds["free__purity"].values[-1]),
            "tweezer_purity_final": float(ds["tweezer__purity"].values[-1]),
            "tweezer": {k.split("__", 1)[1]: v for k, v in at.items() if k.startswith("tweezer__")},
            "initial_occupations": dict(zip(MODE_NAMES, at["initial_occupations"], strict=True)),
            "initial_purity": at["initial_purity"],
            "solver_status": at["solver_status"], "solver_iterations": at["solver_iterations"],
            "solver_time_s": at["solver_time_s"],
            "omega_c_rad_s": at["omega_c_rad_s"]}


def plot(ds: xr.Dataset, out: Path) -> list[Path]:
    """``quantum_expansion.png``: the protocols, the coherence length and the purity against time."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4), constrained_layout=True)
    t = ds.time.values * 1e6
    oc = ds.attrs["omega_c_rad_s"]
    names = ds.attrs["protocols"].split(",")
    releases = [f"{p}_release" for p in names if not math.isnan(ds.attrs[f"{p}_release__time_s"])]
    for i, name in enumerate((*names, *releases, *BASELINES)):
        c = f"C{i}"
        if name in names:
            axes[0].plot(ds[f"{name}__knot_time"] * 1e6, ds[f"{name}__knot_omega"] / oc, color=c,
                         label=ds.attrs[f"{name}__label"])
        xi = ds[f"{name}__coherence_length"].values
        axes[1].semilogy(t, xi / xi[0], color=c, label=name)
        axes[2].semilogy(t, ds[f"{name}__purity"], color=c, label=name)
    axes[0].set(xlabel="time [us]", ylabel="Omega / Omega_c", title="protocols")
    axes[0].legend(fontsize=7)
    axes[1].set(xlabel="time [us]", ylabel=f"coherence length / initial (lab {ds.attrs['axis']})",
                title="coherence length")
    axes[1].legend(fontsize=7)
    axes[2].set(xlabel="time [us]", ylabel="purity", title="purity of the three-axis state")
    return [save_figure(fig, out / "quantum_expansion.png")]


register(StudyKind("quantum_expansion", "state expansion in quantum units (coherence length, purity) "
                   "against free expansion and a lowered tweezer, verified by Monte Carlo",
                   QuantumExpansionParams, compute, summarize, plot, check=_check_params))
