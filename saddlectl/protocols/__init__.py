"""Rotation protocols for state expansion: the protocol object, its linear-Gaussian prediction, optimal
ramps and switching (CasADi + IPOPT) and Monte Carlo verification on the nonlinear simulator.

MPC of the feedback forces is a controller: :mod:`saddlectl.control.mpc`.
"""

from __future__ import annotations

from saddlectl.lazy import lazy_exports

#: public name -> module that defines it (imported on first use: some pull in cvxpy or numba)
_WHERE = {
    "Protocol": "saddlectl.protocols.protocol",
    "read_waveform": "saddlectl.protocols.protocol",
    "ExpansionObjective": "saddlectl.protocols.gaussian",
    "LinearGaussianModel": "saddlectl.protocols.gaussian",
    "directional_variances": "saddlectl.protocols.gaussian",
    "expansion_metrics": "saddlectl.protocols.gaussian",
    "objective_value": "saddlectl.protocols.gaussian",
    "peak_separation_m": "saddlectl.protocols.gaussian",
    "predicted_metrics": "saddlectl.protocols.gaussian",
    "transverse_escape_probability": "saddlectl.protocols.gaussian",
    "CovarianceIntegrator": "saddlectl.protocols.optimal",
    "OptimizationResult": "saddlectl.protocols.optimal",
    "ProblemSetup": "saddlectl.protocols.optimal",
    "optimal_ramp": "saddlectl.protocols.optimal",
    "optimal_switching": "saddlectl.protocols.optimal",
    "orientation_targets": "saddlectl.protocols.optimal",
    "verify": "saddlectl.protocols.verify",
}

__all__ = [
    "CovarianceIntegrator",
    "ExpansionObjective",
    "LinearGaussianModel",
    "OptimizationResult",
    "ProblemSetup",
    "Protocol",
    "directional_variances",
    "expansion_metrics",
    "objective_value",
    "optimal_ramp",
    "optimal_switching",
    "orientation_targets",
    "peak_separation_m",
    "predicted_metrics",
    "read_waveform",
    "transverse_escape_probability",
    "verify",
]


__getattr__, __dir__ = lazy_exports(__name__, _WHERE, globals())
