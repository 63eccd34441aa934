"""The one Van Loan routine: exponential and hold integral of a block-triangular generator, batched.

``exp([[A, B], [0, S]] tau)`` holds ``e^{A tau}`` and ``int_0^tau e^{A (tau - s)} B e^{S s} ds`` (Van
Loan 1978); the sampled plants, the LQG discretisation and the noise integrals all take their
exponentials from :func:`van_loan`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from saddlectl.errors import ConfigError
from saddlectl.linalg.expm import expm_batch

__all__ = ["VanLoanBlocks", "van_loan"]


@dataclass(frozen=True)
class VanLoanBlocks:
    """Blocks of exp([[A, B], [0, S]] tau) (see :func:`van_loan`).

    Attributes
    ----------
    exponential : ndarray (..., n, n)
        e^{A tau}.
    integral : ndarray (..., n, m)
        int_0^tau e^{A (tau - s)} B e^{S s} ds.
    """

    exponential: np.ndarray
    integral: np.ndarray


def van_loan(a, b, tau_s: float, *, s=None) -> VanLoanBlocks:
    """Exponential and hold integral of one constant block-triangular generator, batched.

    Parameters
    ----------
    a : array_like (..., n, n)
        Generator A [1/time unit of ``tau_s``].
    b : array_like (..., n, m)
        Coupling B (any units; the integral has those of B times ``tau_s``).
    tau_s : float
        Duration [the time unit of ``a``].
    s : array_like (..., m, m), optional
        Generator S of the coupled part (default 0: the zero-order hold of an input held constant).

    Returns
    -------
    VanLoanBlocks
        e^{A tau_s} and int_0^tau_s e^{A (tau_s - s)} B e^{S s} ds, with the broadcast batch shape.
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    n, m = a.shape[-1], b.shape[-1]
    if a.shape[-2] != n or b.shape[-2] != n:
        raise ConfigError(f"van_loan: a must be (..., n, n) and b (..., n, m), got {a.shape}, {b.shape}")
    batch = np.broadcast_shapes(a.shape[:-2], b.shape[:-2],
                                () if s is None else np.shape(s)[:-2])
    big = np.zeros((*batch, n + m, n + m))
    big[..., :n, :n] = a
    big[..., :n, n:] = b
    if s is not None:
        big[..., n:, n:] = s
    e = expm_batch((big * tau_s).reshape(-1, n + m, n + m)).reshape(*batch, n + m, n + m)
    return VanLoanBlocks(exponential=e[..., :n, :n], integral=e[..., :n, n:])
