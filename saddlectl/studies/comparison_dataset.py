"""The dataset of a comparison of expansion methods (``quantum_expansion``): stored and read back.

Each method (a protocol or a baseline) is a label of the ``method`` dimension for its curves and
figures at T (:class:`~saddlectl.protocols.comparison.CoherenceFigures`); the protocols' own figures
(knots, light-off, solver, the MPC search) run along ``protocol``, the Monte Carlo checks'
(:func:`~saddlectl.verification.protocols.figures_at_T`) along ``check``. Figures only some
protocols have are NaN (or "") for the others and left out when read back.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from saddlectl.protocols.comparison import NOISES
from saddlectl.quantum.gaussian_states import LAB_AXES
from saddlectl.results import padded

__all__ = ["check_summary", "check_variables", "figures_summary", "method_figures", "method_scalars",
           "method_variables", "per_axis", "protocol_extras", "protocol_variables"]


#: per-method figures at T of :class:`CoherenceFigures` (variable, attribute of its ``exact``)
_EXACT = {"exact_coherence_length_m": "coherence_length_m", "exact_purity_final": "purity",
          "exact_purity_sigma": "purity_sigma",
          "gaussian_part_coherence_length_m": "gaussian_coherence_length_m"}
#: per-protocol figures that only some methods have (the optimisers' solver, the MPC search)
_SOLVER = ("solver_status", "solver_iterations", "solver_time_s", "solver_kkt_residual")
_MPC = ("admissible", "ramp_duration_s", "active_force_fraction")
_SEARCHED = ("searched_ramp_duration_s", "searched_coherence_length_gain")
#: the Monte Carlo figures at T of each check (:func:`figures_at_T`), by variable
_CHECK = ("simulated_position_std_m", "mc_predicted_position_std_m", "std_ratio_sigma",
          "survival_fraction", "linear_failure_time_s", "n_particles")


def method_figures(fig) -> dict:
    """The curves, the exact figures at T (gas as collisions: xi, purity, the coherence function;
    xi with the gas alone) and the decoherence split of :class:`CoherenceFigures` ``fig``."""
    c, exact = fig.curves, fig.exact
    return {"coherence_length": c.coherence_length_m()[:, fig.axis], "purity": c.purity(),
            "predicted_position_std": c.position_std_m(), "coherence_function": exact.coherence,
            "gaussian_part_coherence_function": exact.gaussian_coherence,
            **{var: getattr(exact, name) for var, name in _EXACT.items()},
            "exact_coherence_length_gas_only_m": fig.exact_gas_only.coherence_length_m,
            "coherence_length_only": [fig.coherence_length_only_m[n] for n in NOISES]}


_METHOD_DIMS = {"coherence_length": (("time",), "m"), "purity": (("time",), "1"),
                "predicted_position_std": (("time", "axis"), "m"),
                "coherence_function": (("separation_ratio",), "1"),
                "gaussian_part_coherence_function": (("separation_ratio",), "1"),
                "exact_coherence_length_m": ((), "m"), "exact_purity_final": ((), "1"),
                "exact_purity_sigma": ((), "1"), "gaussian_part_coherence_length_m": ((), "m"),
                "exact_coherence_length_gas_only_m": ((), "m"), "coherence_length_only": (("noise",), "m")}


def protocol_variables(rows: list[dict]) -> dict:
    """Variables along ``protocol`` from one dict per protocol (absent figures NaN or "")."""
    out = {"knot_time": (("protocol", "knot"), padded([r["knot_time"] for r in rows]), {"units": "s"}),
           "knot_omega": (("protocol", "knot"), padded([r["knot_omega"] for r in rows]), {"units": "rad/s"})}
    for key in ("label", "solver_status"):
        out[key] = (("protocol",), np.array([str(r.get(key, "")) for r in rows]), {"units": "1"})
    for key in ("escape_probability", "light_off_s", "stop_time_s", "decoherence_factor",
                "gaussian_decoherence_factor", "light_on_coherence_length_gain", "light_on_purity_final",
                *_SOLVER[1:], *_MPC):
        unit = "s" if key.endswith("_s") else "1"
        out[key] = (("protocol",), np.array([float(r.get(key, math.nan)) for r in rows]), {"units": unit})
    for key in _SEARCHED:
        unit = "s" if key.endswith("_s") else "1"
        out[key] = (("protocol", "searched"), padded([np.asarray(r.get(key, []), float) for r in rows]),
                    {"units": unit})
    return out


def check_variables(checks: dict[str, dict]) -> dict:
    """Variables along ``check`` of the :func:`figures_at_T` of each Monte Carlo check."""
    out = {}
    for key in _CHECK:
        unit = "m" if key.endswith("_m") else ("s" if key.endswith("_s") else "1")
        dims = ("check", "axis") if key.endswith("position_std_m") else ("check",)
        out[f"check_{key}"] = (dims, np.array([f[key] for f in checks.values()], float), {"units": unit})
    return out


def check_summary(ds: xr.Dataset, key: str, *, mc_predicted: bool = True) -> dict:
    """The Monte Carlo figures at T of check ``key`` (empty when it was not run)."""
    if key not in ds.check.values:
        return {}
    c = ds.sel(check=key)
    return {"simulated_position_std_m": per_axis(c.check_simulated_position_std_m.values.tolist()),
            **({"mc_predicted_position_std_m": per_axis(c.check_mc_predicted_position_std_m.values.tolist())}
               if mc_predicted else {}),
            "simulated_std_ratio_sigma": float(c.check_std_ratio_sigma),
            "survival_fraction": float(c.check_survival_fraction),
            "linear_failure_time_s": float(c.check_linear_failure_time_s)}


def figures_summary(ds: xr.Dataset, name: str) -> dict:
    """xi (initial, exact and Gaussian at T) and its gains, the purity at T, the decoherence split
    (xi at T [m] with each channel alone: the gas as collisions, ``gas_only_m``, and quadratic)."""
    m = ds.sel({"method": name})
    xi, exact = m.coherence_length.values, float(m.exact_coherence_length_m)
    return {"coherence_length_m": {"initial": float(xi[0]), "final": exact, "gaussian_final": float(xi[-1])},
            "coherence_length_gain": exact / float(xi[0]),
            "gaussian_coherence_length_gain": float(xi[-1] / xi[0]),
            "purity_final": float(m.exact_purity_final),
            "purity_final_sigma": float(m.exact_purity_sigma),
            "gaussian_purity_final": float(m.purity.values[-1]),
            "decoherence": {"gas_only_m": float(m.exact_coherence_length_gas_only_m),
                            **{f"{'gaussian_gas' if n == 'gas' else n}_only_m":
                               float(m.coherence_length_only.sel(noise=n)) for n in NOISES}}}


def protocol_extras(ds: xr.Dataset, name: str) -> dict:
    """The figures only some methods have: the optimiser's solver, the MPC search, the Monte Carlo
    check's particle count (those present for ``name``)."""
    p = ds.sel(protocol=name)
    out = {"escape_probability": float(p.escape_probability)}
    if name in ds.check.values:
        out["n_particles"] = int(ds.check_n_particles.sel(check=name))
    if str(p.solver_status.values):
        out.update({"solver_status": str(p.solver_status.values),
                    "solver_iterations": int(p.solver_iterations), "solver_time_s": float(p.solver_time_s),
                    "solver_kkt_residual": float(p.solver_kkt_residual)})
    if math.isfinite(float(p.ramp_duration_s)):
        searched = np.isfinite(p.searched_ramp_duration_s.values)
        out.update({"admissible": int(p.admissible), "ramp_duration_s": float(p.ramp_duration_s),
                    **{key: p[key].values[searched].tolist() for key in _SEARCHED},
                    "active_force_fraction": float(p.active_force_fraction)})
    return out


def method_variables(figures: dict[str, dict]) -> dict:
    """Variables along ``method`` from :func:`method_figures` of each method (in order)."""
    return {var: (("method", *dims), np.array([f[var] for f in figures.values()], float), {"units": unit})
            for var, (dims, unit) in _METHOD_DIMS.items()}


def per_axis(values) -> dict:
    """``{"x": .., "y": .., "z": ..}`` of three per-axis values."""
    return dict(zip(LAB_AXES, values, strict=True))


def method_scalars(ds: xr.Dataset, name: str) -> dict:
    """The exact figures at T of method ``name`` and its xi at T with each channel alone [m, 1]."""
    m = ds.sel({"method": name})
    return {**{var: float(m[var]) for var in (*_EXACT, "exact_coherence_length_gas_only_m")},
            **{f"coherence_length_{n}_only_m": float(m.coherence_length_only.sel(noise=n)) for n in NOISES}}
