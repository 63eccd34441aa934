"""Stability of the linearised trap: Floquet analysis of periodic linear systems (one single and one
batched API), the lab-frame periodic model of the saddle, and its response to technical noise.

``from saddlectl.stability import floquet`` gives the function :func:`floquet`; the module that
holds it is :mod:`saddlectl.stability.floquet_analysis`. The names below are imported on first use
(the lab-frame model needs CasADi); everything else stays importable from its module
(:mod:`~saddlectl.stability.floquet_analysis`, :mod:`~saddlectl.stability.lab_frame`,
:mod:`~saddlectl.stability.noise_model`, :mod:`~saddlectl.stability.noise_response`,
:mod:`~saddlectl.stability.coloured_noise`, :mod:`~saddlectl.stability.threshold`,
:mod:`~saddlectl.stability.lens`).
"""

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from saddlectl.stability.coloured_noise import coloured_response
    from saddlectl.stability.floquet_analysis import (
        FloquetBatchResult,
        FloquetResult,
        FloquetStatus,
        floquet,
        floquet_batch,
        lti_multipliers,
        transition_factors,
    )
    from saddlectl.stability.lab_frame import PeriodicLinearModel, lab_floquet, lab_frame_system
    from saddlectl.stability.noise_model import NoiseLevels, NoiseResponse
    from saddlectl.stability.noise_response import (
        ms_stability_limit,
        setup_noise_response,
        technical_noise_response,
        white_response,
    )

__all__ = [
    "FloquetBatchResult",
    "FloquetResult",
    "FloquetStatus",
    "NoiseLevels",
    "NoiseResponse",
    "PeriodicLinearModel",
    "coloured_response",
    "floquet",
    "floquet_batch",
    "lab_floquet",
    "lab_frame_system",
    "lti_multipliers",
    "ms_stability_limit",
    "setup_noise_response",
    "technical_noise_response",
    "transition_factors",
    "white_response",
]

if not TYPE_CHECKING:
    from saddlectl.lazy import lazy_exports

    __getattr__, __dir__ = lazy_exports(__name__, globals())
