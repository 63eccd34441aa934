"""Study kind ``recovery``: bring the particle back after a state expansion and cool it again.

One cycle on the nonlinear simulator: the particle, feedback-cooled in the rotating saddle at
omega0, is expanded by the optimal switching protocol (rotation stopped at T, see
:func:`~saddlectl.protocols.optimal.optimal_switching`); from T the rotation is spun up at the
slew limit to a peak rate, then brought to omega0 at the slew limit and held, and the LQG feedback
of the initial state (designed at omega0, :func:`~saddlectl.control.lqg.design_lti_lqg`, sampled
by :class:`~saddlectl.control.lqg.RotatingLqgController`) is switched on when Omega has settled.

* the **naive** recovery jumps back to omega0 (peak = omega0);
* the **optimised** one takes the peak among ``peak_omega_ratios`` with the highest predicted
  recapture probability, ``1 - max_t P(|r_perp(t)| > f l_peak)`` over the recovery (the linear
  Gaussian prediction from the expanded state; f l_peak the linear region of the expansion
  objective): a stiffer trap during the recapture against a longer spin-up.

Reported per recovery: ``recapture_fraction`` (alive and inside the linear region at the end of
the cooling window) with its binomial sigma and one-sided 95 % lower bound,
``predicted_recapture``, ``time_to_recool_s`` (from feedback on until every normal-mode
occupation of the recaptured ensemble, at omega0, is first within ``recool_tolerance`` of the
initial occupation, the tolerance widened by three sigma of the ensemble estimate; NaN if not
within the cooling window) and ``cycle_time_s`` (expansion start
to re-cooled: the repetition period).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import xarray as xr
from pydantic import Field
from scipy import stats

from saddlectl.control.lqg import RotatingLqgController, design_lti_lqg
from saddlectl.errors import ConfigError
from saddlectl.io.waveforms import write_waveform
from saddlectl.protocols.gaussian import peak_separation_m, transverse_escape_probability
from saddlectl.protocols.optimal import optimal_switching
from saddlectl.protocols.protocol import Protocol
from saddlectl.quantum.gaussian_states import GaussianState
from saddlectl.quantum.normal_modes import MODE_NAMES, normal_modes
from saddlectl.simulator import simulate
from saddlectl.simulator.core import to_rotating_frame
from saddlectl.studies.figures import save_figure
from saddlectl.studies.kinds.expansion import ExpansionParams, setup_problem
from saddlectl.studies.registry import StudyKind, register

RECOVERIES = ("optimised", "naive")


class RecoveryParams(ExpansionParams):
    """Parameters of ``recovery``: the expansion (as the expansion kinds) and the recovery."""

    levels_omega_ratio: list[float] = Field(default=[1.5, 1.05, 0.0],
                                            description="levels of the expansion's switching protocol")
    grid_points: int = Field(default=12, ge=2)
    max_iter: int = Field(default=200, ge=1)
    peak_omega_ratios: list[float] = Field(
        default=[1.5, 1.75, 2.0], min_length=1,
        description="peak Omega / Omega_c of the spin-up candidates (omega0_ratio is the naive one)")
    sample_rate_hz: float = Field(default=10e6, gt=0, description="LQG sample rate")
    cooling_s: float = Field(default=60e-6, gt=0, description="feedback window after Omega settles")
    recool_tolerance: float = Field(default=0.1, gt=0, description="re-cooled: occupations <= (1 + tol) n0")
    n_predicted: int = Field(default=60, ge=2, description="times of the predicted escape probability")


def _check_params(params: RecoveryParams, setup_data: dict) -> None:
    for i, r in enumerate(params.peak_omega_ratios):
        if not params.omega0_ratio <= r <= params.omega_max_ratio:
            raise ConfigError(f"params.peak_omega_ratios.{i}: got {r!r}, expected within "
                              f"[omega0_ratio = {params.omega0_ratio}, omega_max_ratio = "
                              f"{params.omega_max_ratio}]")
    if params.duration_s * params.sample_rate_hz < 1:
        raise ConfigError(f"params.sample_rate_hz: got {params.sample_rate_hz!r}, expected at least "
                          "one sample per expansion")


def recovery_protocol(expansion: Protocol, *, peak_rad_s: float, omega0_rad_s: float, cooling_s: float,
                      label: str) -> tuple[Protocol, float]:
    """(expansion + spin-up to the peak + down to omega0 + hold, time Omega settles at omega0 [s]).

    The spin-up starts at the expansion's end T, at the slew limit both ways.
    """
    slew = expansion.slew_limit_rad_s2
    t_end = expansion.duration_s
    times, omegas = list(expansion.times_s), list(expansion.omega_rad_s)
    t_peak = t_end + peak_rad_s / slew
    settle = t_peak + (peak_rad_s - omega0_rad_s) / slew
    for t, w in ((t_peak, peak_rad_s), (settle, omega0_rad_s), (settle + cooling_s, omega0_rad_s)):
        if t > times[-1]:
            times.append(t)
            omegas.append(w)
    pr = Protocol(np.array(times), np.array(omegas), omega_max_rad_s=expansion.omega_max_rad_s,
                  slew_limit_rad_s2=slew, theta0_rad=expansion.theta0_rad, label=label).check()
    return pr, settle


def predicted_recapture(lgm, protocol: Protocol, covariance0, *, start_s: float, settle_s: float,
                        radius_m: float, n: int) -> float:
    """1 - the largest predicted P(|r_perp| > radius) on [start, settle] (linear Gaussian model)."""
    times = np.linspace(start_s, settle_s, n)
    _, covs = lgm.propagate(protocol, np.r_[0.0, times], covariance0)
    p_esc = [transverse_escape_probability(c[0, 0], c[0, 1], c[1, 1], radius_m) for c in covs[1:]]
    return float(1.0 - max(p_esc))


def _occupation_trace(ds, modes, eq: np.ndarray, radius: float):
    """(n_times, 3) normal-mode occupations of the particles inside the region, and their count."""
    rot = to_rotating_frame(ds)
    rel = rot["position"].values - eq
    states = np.concatenate([rel, rot["velocity"].values], axis=-1)
    inside = np.all(np.isfinite(states), axis=-1) & (np.hypot(rel[..., 0], rel[..., 1]) < radius)
    occ = np.full((states.shape[0], 3), np.nan)
    counts = inside.sum(axis=1)
    for i in range(states.shape[0]):
        if counts[i] > 6:
            s = states[i, inside[i]]
            occ[i] = modes.occupations(s.T @ s / counts[i])
    return occ, counts


def _lower_bound_95(k: int, n: int) -> float:
    """One-sided 95 % Clopper-Pearson lower bound of a fraction k / n (1 - 3/n-like for k = n)."""
    return float(stats.beta.ppf(0.05, k, n - k + 1)) if k > 0 else 0.0


def compute(model, params: RecoveryParams, ctx) -> xr.Dataset:
    """Expansion, the spin-up candidates' predicted recapture, both recoveries on the simulator."""
    lgm, setup, oc = setup_problem(model, params)
    w0 = setup.omega0_rad_s
    levels = [r * oc for r in params.levels_omega_ratio]
    levels[0] = w0
    expansion = optimal_switching(lgm, setup, levels, grid_points=6 if ctx.smoke else params.grid_points,
                                  starts=1 if ctx.smoke else 4,
                                  max_iter=10 if ctx.smoke else params.max_iter).protocol
    radius = params.objective.linear_fraction * peak_separation_m(model)
    candidates = []
    for ratio in params.peak_omega_ratios:
        pr, settle = recovery_protocol(expansion, peak_rad_s=ratio * oc, omega0_rad_s=w0,
                                       cooling_s=params.cooling_s, label=f"peak {ratio:g} Omega_c")
        pred = predicted_recapture(lgm, pr, setup.covariance0, start_s=setup.duration_s,
                                   settle_s=settle, radius_m=radius, n=params.n_predicted)
        candidates.append((pred, -settle, ratio, pr, settle))
    best = max(candidates)
    naive = recovery_protocol(expansion, peak_rad_s=w0, omega0_rad_s=w0, cooling_s=params.cooling_s,
                              label="naive: back to omega0")
    naive_pred = predicted_recapture(lgm, naive[0], setup.covariance0, start_s=setup.duration_s,
                                     settle_s=naive[1], radius_m=radius, n=params.n_predicted)
    modes = normal_modes(model, w0)
    n0 = GaussianState.from_lab(setup.covariance0, theta_rad=params.theta0_rad, omega_rad_s=w0,
                                mass_kg=lgm.mass_kg).occupations(modes)
    design = design_lti_lqg(model, w0, input_weight=params.initial.input_weight)
    n = min(params.n_particles, 24) if ctx.smoke else params.n_particles
    eq = np.asarray(model.equilibrium_state[:3], float)
    data, attrs = {}, {"omega_c_rad_s": oc, "initial_occupations": n0.tolist(),
                       "candidates_peak_omega_ratio": [c[2] for c in candidates],
                       "candidates_predicted_recapture": [c[0] for c in candidates],
                       "expansion_duration_s": setup.duration_s, "n_particles": n,
                       "linear_radius_m": radius}
    for name, (pr, settle), pred in (("optimised", (best[3], best[4]), best[0]),
                                     ("naive", naive, naive_pred)):
        theta_settle = float(pr.theta(settle))
        ctrl = RotatingLqgController(design, params.sample_rate_hz, eq, n,
                                     theta0_rad=theta_settle - w0 * settle, feedback_on_s=settle)
        total = pr.duration_s
        n_steps = round(total / params.dt_s)
        initial = lgm.sample_initial_states(setup.covariance0, n,
                                            np.random.SeedSequence(ctx.seed).spawn(1)[0])
        ds = simulate(model, omega=pr.schedule, duration_s=total, dt_s=params.dt_s, n_particles=n,
                      seed=ctx.seed, plant=params.plant, save_every=max(1, n_steps // params.n_snapshots),
                      initial=initial, controller=ctrl, sample_rate_hz=params.sample_rate_hz,
                      show_progress=ctx.show_progress)
        occ, counts = _occupation_trace(ds, modes, eq, radius)
        times = ds.time.values
        captured = counts[-1] / n
        allowed = (1 + params.recool_tolerance) * n0 * (1 + 3 * math.sqrt(2 / max(counts[-1], 1)))
        cold = np.nonzero(np.all(occ <= allowed, axis=1) & (times >= settle))[0]
        recool = float(times[cold[0]] - settle) if cold.size else math.nan  # first crossing
        data[f"{name}__time"] = ((f"{name}__time",), times, {"units": "s"})
        data[f"{name}__occupation"] = ((f"{name}__time", "mode"), occ, {"units": "1"})
        data[f"{name}__inside_fraction"] = ((f"{name}__time",), counts / n, {"units": "1"})
        data[f"{name}__knot_time"] = ((f"{name}__knot",), pr.times_s, {"units": "s"})
        data[f"{name}__knot_omega"] = ((f"{name}__knot",), pr.omega_rad_s, {"units": "rad/s"})
        attrs.update({f"{name}__label": pr.label, f"{name}__settle_time_s": settle,
                      f"{name}__recapture_fraction": float(captured),
                      f"{name}__recapture_sigma": float(math.sqrt(max(captured * (1 - captured), 0) / n)),
                      f"{name}__recapture_lower_95": _lower_bound_95(int(counts[-1]), n),
                      f"{name}__predicted_recapture": pred,
                      f"{name}__time_to_recool_s": recool,
                      f"{name}__cycle_time_s": settle + recool,
                      f"{name}__final_occupations": occ[-1].tolist()})
        for fmt in ("csv", "npz"):
            ctx.export(f"waveform_{name}.{fmt}", lambda path, pr=pr: write_waveform(
                pr, path, sample_rate_hz=params.waveform_sample_rate_hz))
    ds_out = xr.Dataset(data, coords={"mode": ("mode", list(MODE_NAMES), {"units": "1"})})
    for v in ds_out.coords:
        ds_out[v].attrs.setdefault("units", "1")
    ds_out.attrs = attrs
    return ds_out


def summarize(ds: xr.Dataset) -> dict:
    """The optimised recovery at top level, both below, with the naive one's figures."""
    at = ds.attrs
    per = {name: {key: at[f"{name}__{key}"] for key in (
        "label", "recapture_fraction", "recapture_sigma", "recapture_lower_95", "predicted_recapture",
        "time_to_recool_s",
        "cycle_time_s", "settle_time_s", "final_occupations")} for name in RECOVERIES}
    return {**per["optimised"], "recoveries": per,
            "naive_recapture_fraction": per["naive"]["recapture_fraction"],
            "naive_predicted_recapture": per["naive"]["predicted_recapture"],
            "initial_occupations": dict(zip(MODE_NAMES, at["initial_occupations"], strict=True)),
            "candidates": dict(zip(map(str, at["candidates_peak_omega_ratio"]),
                                   at["candidates_predicted_recapture"], strict=True)),
            "n_particles": at["n_particles"], "omega_c_rad_s": at["omega_c_rad_s"]}


def plot(ds: xr.Dataset, out: Path) -> list[Path]:
    """``recovery.png``: Omega(t), the fraction inside the linear region, the occupations."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4), constrained_layout=True)
    oc = ds.attrs["omega_c_rad_s"]
    for i, name in enumerate(RECOVERIES):
        c = f"C{i}"
        t = ds[f"{name}__time"].values * 1e6
        axes[0].plot(ds[f"{name}__knot_time"] * 1e6, ds[f"{name}__knot_omega"] / oc, color=c,
                     label=ds.attrs[f"{name}__label"])
        axes[1].plot(t, ds[f"{name}__inside_fraction"], color=c, label=name)
        for k, ls in enumerate(("-", "--", ":")):
            axes[2].semilogy(t, ds[f"{name}__occupation"].isel(mode=k), ls, color=c,
                             label=f"{name} {MODE_NAMES[k]}")
        axes[2].axvline(ds.attrs[f"{name}__settle_time_s"] * 1e6, color=c, lw=0.5)
    for k, n0 in enumerate(ds.attrs["initial_occupations"]):
        axes[2].axhline(n0, color="k", lw=0.5, ls=("-", "--", ":")[k])
    axes[0].set(xlabel="time [us]", ylabel="Omega / Omega_c", title="expansion + recovery")
    axes[0].legend(fontsize=7)
    axes[1].set(xlabel="time [us]", ylabel="fraction inside the linear region", ylim=(0, 1.05),
                title="recapture (nonlinear plant)")
    axes[2].set(xlabel="time [us]", ylabel="normal-mode occupation (inside)",
                title="re-cooling (black: initial)")
    axes[2].legend(fontsize=6)
    return [save_figure(fig, out / "recovery.png")]


register(StudyKind("recovery", "recapture and re-cooling after a state expansion (spin-up, LQG on), "
                   "optimised against the naive jump back, on the nonlinear plant", RecoveryParams,
                   compute, summarize, plot, check=_check_params))
