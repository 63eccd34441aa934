"""Diagonal balancing of (time-varying) matrices by exact powers of 2.

A similarity ``D^-1 A D`` with ``D = diag(d)``, ``d_i`` powers of 2, changes no eigenvalue,
Floquet multiplier or Riccati solution (``X -> D X D``) and is exact in floating point; it makes
step-size rules and exponentials independent of the units of the state (a saddle written in SI,
positions in m and velocities in m/s, has ``||A|| ~ omega^2 ~ 1e13 /s`` while its motion has
the time scale ``1 / omega ~ 1 us``; balanced, ``||D^-1 A D|| ~ omega``).

The scaling is computed once for a whole period from the mean of ``|A(t_i)|`` over sample times
(LAPACK ``gebal`` through :func:`scipy.linalg.matrix_balance`, without permutation), the periodic
analogue of the balancing :func:`scipy.linalg.solve_continuous_are` applies to its Hamiltonian.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

__all__ = ["balancing_scales"]

_MAX_EXPONENT = 256  # |log2 d_i| is capped (gebal can go far on nearly decoupled blocks)


def balancing_scales(mats, *, symplectic: bool = False) -> np.ndarray:
    """Powers of 2 ``d`` such that ``diag(d)^-1 A diag(d)`` is balanced on average.

    Parameters
    ----------
    mats : array_like, shape (m, m) or (K, m, m)
        One matrix or samples ``A(t_k)`` (any units; only ratios of entries matter).
    symplectic : bool
        For a Hamiltonian / symplectic ``2n x 2n`` structure: return ``d`` of length ``n`` for the
        symplectic scaling ``diag(D^-1, D) H diag(D, D^-1)``, ``D = diag(d)`` (Benner's symmetric
        choice, ``d = 2^-round((log2 s_2 - log2 s_1) / 2)`` from the gebal scales
        ``s = (s_1, s_2)``), which keeps ``H`` Hamiltonian.

    Returns
    -------
    ndarray, shape (m,) or (m // 2,)
        The scales ``d`` (dimensionless powers of 2); all ones when there is nothing to balance
        (no off-diagonal entries, or non-finite input).
    """
    a = np.abs(np.asarray(mats, dtype=float))
    if a.ndim == 3:
        a = np.mean(a, axis=0) if a.shape[0] else np.zeros(a.shape[1:])
    m = a.shape[0]
    size = m // 2 if symplectic else m
    M = a.copy()
    np.fill_diagonal(M, 0.0)
    if not np.any(M) or not np.all(np.isfinite(M)):
        return np.ones(size)
    _, (sca, _) = sla.matrix_balance(M, permute=False, separate=True)
    lg = np.clip(np.round(np.log2(sca)), -_MAX_EXPONENT, _MAX_EXPONENT)
    if symplectic:
        return 2.0 ** (-np.round((lg[size:] - lg[:size]) / 2.0))
    return 2.0**lg
