"""Rotation protocols for state expansion: the protocol object, its linear-Gaussian prediction, optimal
ramps and switching (CasADi + IPOPT), and the coherence length and purity of the expanded state
(:mod:`saddlectl.protocols.coherence`).

MPC of the feedback forces is a controller: :mod:`saddlectl.control.mpc`; the Monte Carlo check of a
protocol on the simulator is :mod:`saddlectl.verification.protocols`.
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
    "CoherencePropagation": "saddlectl.protocols.coherence",
    "axis_occupations": "saddlectl.protocols.coherence",
    "free_jacobian": "saddlectl.protocols.coherence",
    "lowered_frequency_ratio": "saddlectl.protocols.coherence",
    "marginal_determinants": "saddlectl.protocols.coherence",
    "oscillator_jacobian": "saddlectl.protocols.coherence",
    "propagate_coherence": "saddlectl.protocols.coherence",
    "velocity_noise": "saddlectl.protocols.coherence",
}

__all__ = [
    "CoherencePropagation",
    "CovarianceIntegrator",
    "ExpansionObjective",
    "LinearGaussianModel",
    "OptimizationResult",
    "ProblemSetup",
    "Protocol",
    "axis_occupations",
    "directional_variances",
    "expansion_metrics",
    "free_jacobian",
    "lowered_frequency_ratio",
    "marginal_determinants",
    "objective_value",
    "optimal_ramp",
    "optimal_switching",
    "orientation_targets",
    "oscillator_jacobian",
    "peak_separation_m",
    "predicted_metrics",
    "propagate_coherence",
    "read_waveform",
    "transverse_escape_probability",
    "velocity_noise",
]


__getattr__, __dir__ = lazy_exports(__name__, _WHERE, globals())
