"""Structured dense linear algebra for saddlectl.

* :mod:`~saddlectl.linalg.periodic_schur`: periodic Schur form of matrix products;
* :mod:`~saddlectl.linalg.magnus`: the (one) batched Magnus-6 transition step;
* :mod:`~saddlectl.linalg.expm`: batched Padé-13 matrix exponential;
* :mod:`~saddlectl.linalg.balance`: diagonal balancing by powers of 2;
* :mod:`~saddlectl.linalg.pencils`: collapsed products of matrix pencils;
* :func:`gaussian_samples` (module ``saddlectl.linalg.gaussian_samples``): the one sampler of
  Gaussian vectors from a covariance, exact for singular positive semidefinite ones.

The function ``periodic_schur`` is deliberately *not* re-exported here: the name
``saddlectl.linalg.periodic_schur`` must stay the submodule (``import
saddlectl.linalg.periodic_schur as ps`` would otherwise give the function). Use
``from saddlectl.linalg.periodic_schur import periodic_schur``.
"""

from saddlectl.linalg.balance import balancing_scales
from saddlectl.linalg.gaussian_samples import gaussian_samples
from saddlectl.linalg.magnus import (
    magnus6_exponent,
    magnus6_nodes,
    magnus6_step,
    transition_product,
)
from saddlectl.linalg.periodic_schur import (
    PeriodicSchur,
    invariant_subspace,
    periodic_eigvals,
    periodic_hessenberg,
    reorder_periodic_schur,
)

__all__ = [
    "PeriodicSchur",
    "balancing_scales",
    "gaussian_samples",
    "invariant_subspace",
    "magnus6_exponent",
    "magnus6_nodes",
    "magnus6_step",
    "periodic_eigvals",
    "periodic_hessenberg",
    "reorder_periodic_schur",
    "transition_product",
]
