"""Rotation protocols for state expansion: the protocol object, its linear-Gaussian prediction, optimal
ramps and switching (CasADi + IPOPT), and the coherence length and purity of the expanded state
(:mod:`saddlectl.protocols.coherence`).

MPC of the feedback forces is a controller: :mod:`saddlectl.control.mpc`; the Monte Carlo check of a
protocol on the simulator is :mod:`saddlectl.verification.protocols`.
"""

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from saddlectl.protocols.coherence import (
        CoherencePropagation,
        propagate_coherence,
        protocol_coherence,
    )
    from saddlectl.protocols.gaussian import (
        ExpansionObjective,
        expansion_metrics,
        initial_covariance,
        predicted_metrics,
    )
    from saddlectl.protocols.optimal import (
        OptimizationResult,
        ProblemSetup,
        optimal_ramp,
        optimal_switching,
    )
    from saddlectl.protocols.protocol import Protocol

__all__ = [
    "CoherencePropagation",
    "ExpansionObjective",
    "OptimizationResult",
    "ProblemSetup",
    "Protocol",
    "expansion_metrics",
    "initial_covariance",
    "optimal_ramp",
    "optimal_switching",
    "predicted_metrics",
    "propagate_coherence",
    "protocol_coherence",
]

if not TYPE_CHECKING:
    from saddlectl.lazy import lazy_exports

    __getattr__, __dir__ = lazy_exports(__name__, globals())
