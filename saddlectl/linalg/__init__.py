"""Structured dense linear algebra for saddlectl (periodic Schur form of matrix products).

The function ``periodic_schur`` is deliberately *not* re-exported here: the name
``saddlectl.linalg.periodic_schur`` must stay the submodule (``import
saddlectl.linalg.periodic_schur as ps`` would otherwise give the function). Use
``from saddlectl.linalg.periodic_schur import periodic_schur``.
"""

from saddlectl.linalg.periodic_schur import (
    PeriodicSchur,
    invariant_subspace,
    periodic_eigvals,
    periodic_hessenberg,
    reorder_periodic_schur,
)

__all__ = [
    "PeriodicSchur",
    "invariant_subspace",
    "periodic_eigvals",
    "periodic_hessenberg",
    "reorder_periodic_schur",
]
