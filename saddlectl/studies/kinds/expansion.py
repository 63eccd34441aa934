"""Study kinds ``expansion_ramp``, ``expansion_switching`` and ``expansion_mpc``: stopping the rotation.

Each kind designs protocols that bring Omega from omega0 (the rotating trap the particle was
cooled in) to 0, so that the particle ends on the inverted potential along a chosen lab direction,
predicts the lab-frame covariance at T (linear-Gaussian model), runs every protocol on the
nonlinear simulator (Monte Carlo through the executor, :mod:`saddlectl.verification.protocols`)
and writes the AOM waveforms (``waveform_<protocol>.csv`` and ``.npz``) next to the results.
The parameters and the Monte Carlo check are shared with the other expansion kinds
(:mod:`saddlectl.studies.expansion_setup`).

* ``expansion_ramp``: smooth optimal ramp (CasADi Opti + IPOPT, single shooting), compared with
  a naive linear ramp at the same T;
* ``expansion_switching``: optimal switching times for bang-bang sequences through given levels;
* ``expansion_mpc``: a slow (slew-limited) ramp through the unstable band held by LTV MPC of the
  feedback forces (condensed ensemble QPs, Clarabel for the constrained ones), released for the
  free expansion, against the same ramp without feedback.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr
from pydantic import Field, model_validator

from saddlectl.control.mpc import MpcController, predict_closed_loop
from saddlectl.protocols.gaussian import expansion_metrics, predicted_metrics
from saddlectl.protocols.protocol import Protocol
from saddlectl.results import padded
from saddlectl.studies.expansion_setup import (
    ExpansionParams,
    MpcParams,
    RampParams,
    monte_carlo_check,
    mpc_problem,
    setup_problem,
    study_ramp,
)
from saddlectl.studies.expansion_tasks import optimal_switchings
from saddlectl.studies.figures import OMEGA_RATIO, Figures, math_label, new_figure
from saddlectl.studies.param_checks import check_levels, check_rate_against_omega
from saddlectl.studies.registry import StudyKind, register


class ExpansionRampParams(RampParams):
    """Parameters of ``expansion_ramp``: the ramp's and those of the switching protocol it starts from."""

    warm_start_grid_points: int = Field(default=12, ge=2, description="grid points of the warm start's "
                                        "switching-time search")
    warm_start_starts: int = Field(default=4, ge=1, description="starts of the warm start's search")
    warm_start_max_iter: int = Field(default=200, ge=1, description="IPOPT iterations of the warm start")


class SwitchingParams(ExpansionParams):
    levels_omega_ratio: list[list[float]] = Field(
        default=[[1.5, 0.0], [1.5, 1.05, 0.0]],
        description="level sequences in units of Omega_c (first omega0_ratio, last 0)")
    grid_points: int = Field(default=24, ge=2)
    starts: int = Field(default=4, ge=1, description="starts of each switching-time search")
    max_iter: int = Field(default=200, ge=1)

    @model_validator(mode="after")
    def _levels(self):
        if not self.levels_omega_ratio:
            raise ValueError("levels_omega_ratio: got [], expected at least one level sequence")
        for i, levels in enumerate(self.levels_omega_ratio):
            check_levels(f"levels_omega_ratio.{i}", levels, self.omega0_ratio, self.omega_max_ratio)
        return self


def check_mpc(params: MpcParams, setup_data: dict) -> None:
    """The MPC's sample rate against the rotation it starts from (Omega_c of the setup)."""
    check_rate_against_omega("params.sample_rate_hz", params.sample_rate_hz, "omega0_ratio",
                             params.omega0_ratio, setup_data)


# ---------------------------------------------------------------------- dataset, summary, plot
#: per-protocol numbers of the Monte Carlo check kept in the dataset (the rest are the variables)
_CHECK_KEYS = ("survival_fraction", "index_at_T", "time_at_T_s", "linear_failure_time_s", "linear_radius_m",
               "n_particles", "plant", "sigmas")
#: the series of the check (dimensions after ``protocol``)
_SERIES = {"simulated_std": ("snapshot", "axis"), "predicted_std": ("snapshot", "axis"),
           "std_ratio": ("snapshot", "axis"), "std_ratio_sigma": ("snapshot", "axis"),
           "alive_fraction": ("snapshot",), "outside_linear_fraction": ("snapshot",)}


def _protocol_row(name: str, protocol: Protocol, metrics: dict, check: xr.Dataset,
                  extra: dict | None = None) -> dict:
    """One protocol's knots, metrics, solver figures and Monte Carlo comparison (see :func:`_merge`)."""
    return {"name": name, "check": check, "metrics": metrics, "extra": dict(extra or {}),
            "knot_time": protocol.times_s, "knot_omega": protocol.omega_rad_s,
            "scalars": {"max_abs_domega_dt": protocol.max_abs_domega_dt,
                        "slew_limit_rad_s2": protocol.slew_limit_rad_s2,
                        "final_theta_rad": protocol.final_theta_rad, "label": protocol.label,
                        "theta0_rad": protocol.theta0_rad, "omega_max_rad_s": protocol.omega_max_rad_s,
                        **{k: check.attrs[k] for k in _CHECK_KEYS}}}


def _column(values: list) -> np.ndarray:
    """A per-protocol value as a variable along ``protocol`` (strings, integers, numbers or lists)."""
    if all(isinstance(v, str) for v in values):
        return np.array(values, dtype=str)
    if all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in values):
        return np.array(values, dtype=np.int64)
    if any(np.ndim(v) for v in values):
        return padded([np.atleast_1d(np.asarray(v, float)) for v in values])
    return np.array(values, dtype=float)


def _merge(rows: list[dict], main: str, oc: float) -> xr.Dataset:
    """The protocols along a ``protocol`` dimension: the checks' snapshots (NaN-padded, each protocol
    with its own ``time``), knots, objective metrics along ``metric``, the solver figures (a
    protocol reports those named in its ``solver_keys``) and the protocol's numbers."""
    names = [r["name"] for r in rows]
    data = {"time": (("protocol", "snapshot"), padded([r["check"].time.values for r in rows]),
                     {"units": "s"}),
            "knot_time": (("protocol", "knot"), padded([r["knot_time"] for r in rows]), {"units": "s"}),
            "knot_omega": (("protocol", "knot"), padded([r["knot_omega"] for r in rows]),
                           {"units": "rad/s"})}
    for key, dims in _SERIES.items():
        data[key] = (("protocol", *dims), padded([r["check"][key].values for r in rows]),
                     dict(rows[0]["check"][key].attrs))
    metrics = list(rows[0]["metrics"])
    table = np.array([[r["metrics"][k] for k in metrics] for r in rows], float)
    data["objective"] = (("protocol", "metric"), table, {"units": "1", "long_name": "objective figures"})
    for key in rows[0]["scalars"]:
        values = _column([r["scalars"][key] for r in rows])
        data[key] = (("protocol",), values, {"units": "1"})
    extra_keys = list(dict.fromkeys(k for r in rows for k in r["extra"]))
    for key in extra_keys:
        have = [r["extra"][key] for r in rows if key in r["extra"]]
        fill = "" if isinstance(have[0], str) else -1 if isinstance(have[0], int | np.integer) else math.nan
        values = _column([r["extra"].get(key, fill) for r in rows])
        dims = ("protocol",) if values.ndim == 1 else ("protocol", f"{key}_index")
        data[key] = (dims, values, {"units": "1"})
    data["solver_keys"] = (("protocol",), np.array([", ".join(r["extra"]) for r in rows], dtype=str),
                           {"units": "1", "long_name": "solver figures each protocol reports"})
    ds = xr.Dataset(data, coords={"protocol": ("protocol", names, {"units": "1"}),
                                  "axis": ("axis", ["x", "y", "z"], {"units": "1"}),
                                  "metric": ("metric", metrics, {"units": "1"})})
    ds.attrs.update({"main_protocol": main, "omega_c_rad_s": oc})
    return ds


def _names(ds: xr.Dataset) -> list[str]:
    return [str(n) for n in ds["protocol"].values]


def _value(da: xr.DataArray):
    """A summary entry: str, int, float, or a list of floats without the padding."""
    if da.ndim:
        return [float(v) for v in da.values if np.isfinite(v)]
    if da.dtype.kind in "US":
        return str(da.values)
    return int(da.values) if da.dtype.kind == "i" else float(da.values)


def _protocol_summary(ds: xr.Dataset, name: str) -> dict:
    p = ds.sel(protocol=name)
    i = int(p["index_at_T"])
    at_t = p.isel(snapshot=i)

    def per_axis(var):
        return {a: float(at_t[var].sel(axis=a)) for a in ("x", "y", "z")}

    keys = [k for k in str(p["solver_keys"].values).split(", ") if k]
    return {
        "label": str(p["label"].values),
        "predicted_position_std_m": per_axis("predicted_std"),
        "simulated_position_std_m": per_axis("simulated_std"),
        "std_ratio_at_T": per_axis("std_ratio"),
        "std_ratio_sigma_at_T": float(at_t["std_ratio_sigma"].max()),
        "survival_fraction": float(p["survival_fraction"]),
        "linear_failure_time_s": float(p["linear_failure_time_s"]),
        "simulated_outside_linear_fraction": float(at_t["outside_linear_fraction"]),
        "max_abs_domega_dt": float(p["max_abs_domega_dt"]),
        "slew_limit_rad_s2": float(p["slew_limit_rad_s2"]),
        "objective": {str(m): float(v) for m, v in zip(ds["metric"].values, p["objective"].values,
                                                       strict=True)},
        **{k: _value(p[k]) for k in keys},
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
        p = ds.sel(protocol=name)  # NaN-padded at the end: matplotlib draws nothing there
        axes[0].plot(p["knot_time"] * 1e6, p["knot_omega"] / oc, color=c,
                     label=math_label(str(p["label"].values)))
        t = p["time"] * 1e6
        for axis, ls in (("x", "-"), ("y", "--")):
            axes[1].semilogy(t, p["simulated_std"].sel(axis=axis) * 1e9, ls, color=c, lw=1)
            axes[1].semilogy(t, p["predicted_std"].sel(axis=axis) * 1e9, ls, color="k", lw=0.5)
            axes[2].plot(t, p["std_ratio"].sel(axis=axis), ls, color=c, label=f"{name} {axis}")
    axes[0].axhline(1.0, color="gray", lw=0.5)
    axes[0].set(xlabel="time [µs]", ylabel=OMEGA_RATIO, title="protocols")
    axes[0].legend(fontsize=7)
    axes[1].set(xlabel="time [µs]", ylabel="lab position std [nm]",
                title="simulated (colour) vs linear prediction (black); $x$ solid, $y$ dashed")
    axes[2].axhline(1.0, color="k", lw=0.5)
    axes[2].set(xlabel="time [µs]", ylabel="simulated / predicted std", ylim=(0, 2))
    axes[2].legend(fontsize=7)
    return {"expansion": fig}


# ---------------------------------------------------------------------- expansion_ramp
def compute_ramp(model, params: ExpansionRampParams, ctx) -> xr.Dataset:
    lgm, setup, oc = setup_problem(model, params)
    switching, _ = optimal_switchings(
        model, params, ctx, {"warm_start": params.warm_start_levels_omega_ratio},
        grid_points=params.warm_start_grid_points, starts=params.warm_start_starts,
        max_iter=params.warm_start_max_iter)["warm_start"]
    result, solve_time = study_ramp(lgm, setup, params, switching.protocol)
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
        parts.append(_protocol_row(name, pr, metrics, check, extra))
    return _merge(parts, "smooth", oc)


def _metrics(lgm, setup, protocol):
    return predicted_metrics(lgm, setup.objective, protocol, setup.covariance0)


# ---------------------------------------------------------------------- expansion_switching
def compute_switching(model, params: SwitchingParams, ctx) -> xr.Dataset:
    lgm, setup, oc = setup_problem(model, params)
    names = [f"switching{i}" for i in range(len(params.levels_omega_ratio))]
    results = optimal_switchings(model, params, ctx, dict(zip(names, params.levels_omega_ratio, strict=True)),
                                 grid_points=params.grid_points, starts=params.starts,
                                 max_iter=params.max_iter)
    parts, best = [], None
    for name, ratios in zip(names, params.levels_omega_ratio, strict=True):
        result, _ = results[name]
        check = monte_carlo_check(lgm, result.protocol, setup.covariance0, params, ctx, name)
        parts.append(_protocol_row(
            name, result.protocol, result.metrics, check,
            {"solver_status": result.status, "solver_iterations": result.iterations,
             "solver_objective": result.solver_objective,
             "solver_levels_omega_ratio": np.asarray(ratios, float)}))
        if best is None or result.metrics["objective_J"] < best[1]:
            best = (name, result.metrics["objective_J"])
    return _merge(parts, best[0], oc)


# ---------------------------------------------------------------------- expansion_mpc
def compute_mpc(model, params: MpcParams, ctx) -> xr.Dataset:
    lgm, setup, oc, with_fb, without, settings, total = mpc_problem(model, params)
    p0 = setup.covariance0
    n_fb = math.ceil(total * params.sample_rate_hz) + 1
    closed = predict_closed_loop(lgm, with_fb, settings, p0, n_fb)

    def predicted(ts):
        return closed[np.clip(np.rint(np.asarray(ts) * params.sample_rate_hz).astype(int), 0, n_fb)]

    controller = MpcController(lgm, with_fb, settings, params.n_particles, p0)
    check = monte_carlo_check(lgm, with_fb, p0, params, ctx, "mpc", predicted=predicted,
                              controller=controller, sample_rate_hz=params.sample_rate_hz)
    at = check.attrs
    mpc_attrs = {"mpc_solves": at["controller_solves"],
                 "mpc_median_solve_time_s": at["controller_median_solve_time_s"],
                 "mpc_active_force_fraction": at["controller_active_force_fraction"],
                 "mpc_statuses": at["controller_statuses"],
                 "mpc_force_limit_N": params.force_limit_N,
                 "mpc_sample_rate_hz": params.sample_rate_hz}
    metrics_fb = expansion_metrics(lgm, setup.objective, p0, closed[-1], with_fb.final_theta_rad)
    parts = [_protocol_row("mpc", with_fb, metrics_fb, check, mpc_attrs)]
    check_free = monte_carlo_check(lgm, without, p0, params.model_copy(update={"extend_s": 0.0}), ctx, "free")
    parts.append(_protocol_row("free", without, _metrics(lgm, setup, without), check_free))
    return _merge(parts, "mpc", oc)


register(StudyKind("expansion_ramp", "smooth optimal stop of the rotation (CasADi + IPOPT) for "
                   "state expansion, verified by Monte Carlo", ExpansionRampParams, compute_ramp,
                   summarize, plot))
register(StudyKind("expansion_switching", "optimal switching times of bang-bang Omega sequences "
                   "for state expansion, verified by Monte Carlo", SwitchingParams,
                   compute_switching, summarize, plot))
register(StudyKind("expansion_mpc", "slow stop held by LTV MPC of the feedback forces (condensed "
                   "QPs, Clarabel), released for expansion, verified on the simulator", MpcParams,
                   compute_mpc, summarize, plot, check=check_mpc))
