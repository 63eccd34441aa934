"""Stability of the linearised trap: Floquet analysis of periodic linear systems and the lab-frame
periodic model of the saddle.

``from saddlectl.stability import floquet`` gives the function :func:`floquet`; the module that
holds it is :mod:`saddlectl.stability.floquet_analysis`. The lab-frame model lives in
:mod:`saddlectl.stability.lab_frame` and its Jacobian series in :mod:`saddlectl.linear.lab`
(imported on first use of one of their names, since building them needs CasADi).
"""

from saddlectl.stability.floquet_analysis import (
    FloquetBatchResult,
    FloquetResult,
    FloquetStatus,
    floquet,
    floquet_batch,
    lti_multipliers,
    transition_factors,
)

_LAB_FRAME = (
    "BatchFloquet",
    "PeriodicLinearModel",
    "batch_floquet",
    "lab_floquet",
    "lab_frame_system",
)
_LINEAR = (
    "JacobianSeries",
    "LabLinearization",
    "linearization",
    "modified_lab_dynamics",
    "LabLinearisation",  # deprecated spellings, served with a warning by linear.lab
    "linearisation",
)

__all__ = [
    "BatchFloquet",
    "FloquetBatchResult",
    "FloquetResult",
    "FloquetStatus",
    "JacobianSeries",
    "LabLinearization",
    "PeriodicLinearModel",
    "batch_floquet",
    "floquet",
    "floquet_batch",
    "lab_floquet",
    "lab_frame_system",
    "linearization",
    "lti_multipliers",
    "modified_lab_dynamics",
    "transition_factors",
]


def __getattr__(name: str):
    if name in _LAB_FRAME:
        from saddlectl.stability import lab_frame

        return getattr(lab_frame, name)
    if name in _LINEAR:
        from saddlectl.linear import lab

        return getattr(lab, name)
    raise AttributeError(f"module 'saddlectl.stability' has no attribute {name!r}")
