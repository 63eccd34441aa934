"""The Magnus step: transition matrix of ``x'(t) = A(t) x(t)`` over one short step, batched.

This is the one implementation of the Magnus integrator in saddlectl; the Floquet analysis
(:mod:`saddlectl.stability.floquet_analysis`), the lab-frame stability maps
(:mod:`saddlectl.stability.lab_frame`) and the periodic Riccati solvers
(:mod:`saddlectl.control.riccati.care`) all build their transition matrices from it.

Sixth order (the default everywhere): ``A`` is sampled at the three Gauss–Legendre nodes
``t_n + c_j h``, ``c = 1/2 - sqrt(15)/10, 1/2, 1/2 + sqrt(15)/10`` (:func:`magnus6_nodes`), and
the exponent is the commutator form of Blanes, Casas & Ros, BIT 40 (2000) 434–450, eq. (4.11)
(:func:`magnus6_exponent`)::

    a1 = h A2,   a2 = sqrt(15) h (A3 - A1) / 3,   a3 = 10 h (A3 - 2 A2 + A1) / 3,
    C1 = [a1, a2],   C2 = -[a1, 2 a3 + C1] / 60,
    Omega = a1 + a3 / 12 + [-20 a1 - a3 + C1, a2 + C2] / 240,

with local error ``O((h ||A||)^7)`` (global ``O(h^6)``). The step is ``exp(Omega)``
(:func:`magnus6_step`, with the batched Padé-13 exponential
:func:`saddlectl.linalg.expm.expm_batch`); being an exponential of a Lie-algebra element it keeps
the structure of the flow (symplectic for a Hamiltonian ``A``, orthogonal for a skew one) up to
round-off. The fourth-order two-node variant (``Omega = h (A1 + A2) / 2 + sqrt(3) h^2 [A2, A1] /
12``) is offered as :func:`magnus4_exponent` for order comparisons.

All functions work on stacks: ``A_at_nodes`` has shape ``(..., s, n, n)`` (``s`` nodes per step,
any number of leading batch axes), the step ``h`` is a scalar or an array broadcasting against
the leading axes. Units: ``t`` and ``h`` in s, ``A`` in 1/s, ``Omega`` and the steps
dimensionless (any consistent time unit works, e.g. a normalised time ``tau = t / T``).
The similarity ``D^-1 A D`` with a diagonal ``D`` of powers of 2 commutes with every operation
here except the pivoting of the Padé solve, so balancing a system before stepping it
(:func:`saddlectl.linalg.balance.balancing_scales`) changes the steps only by round-off.
"""

from __future__ import annotations

import math

import numpy as np

from saddlectl.errors import ConfigError
from saddlectl.linalg.expm import expm_batch

__all__ = [
    "MAGNUS4_NODES",
    "MAGNUS6_NODES",
    "magnus4_exponent",
    "magnus6_exponent",
    "magnus6_nodes",
    "magnus6_step",
    "transition_product",
]

_SQ15 = math.sqrt(15.0)
#: Gauss–Legendre nodes of the sixth-order step on the unit interval (dimensionless)
MAGNUS6_NODES = np.array([0.5 - _SQ15 / 10.0, 0.5, 0.5 + _SQ15 / 10.0])
#: Gauss–Legendre nodes of the fourth-order step on the unit interval (dimensionless)
MAGNUS4_NODES = np.array([0.5 - math.sqrt(3.0) / 6.0, 0.5 + math.sqrt(3.0) / 6.0])
MAGNUS6_NODES.setflags(write=False)
MAGNUS4_NODES.setflags(write=False)


def _check_nodes(A_at_nodes, s: int, name: str) -> np.ndarray:
    Av = np.asarray(A_at_nodes, dtype=float)
    if Av.ndim < 3 or Av.shape[-3] != s or Av.shape[-1] != Av.shape[-2]:
        raise ConfigError(
            f"{name}: A_at_nodes must have shape (..., {s}, n, n) (A at the {s} Gauss nodes of "
            f"each step), got {Av.shape}")
    return Av


def _flatten(Av: np.ndarray, h) -> tuple[np.ndarray, np.ndarray | float, tuple[int, ...]]:
    """Stack (..., s, n, n) as (K, s, n, n), h as a float or (K, 1, 1); the result shape (..., n, n).

    Three-dimensional stacks keep numpy's batched products on their fast path.
    """
    batch, n = Av.shape[:-3], Av.shape[-1]
    flat = Av.reshape(-1, *Av.shape[-3:])
    if np.ndim(h) == 0:
        return flat, float(h), (*batch, n, n)
    hh = np.asarray(h, dtype=float)
    try:
        hh = np.broadcast_to(hh, batch)
    except ValueError:
        raise ConfigError(f"h: shape {hh.shape} does not broadcast against the batch shape "
                          f"{batch} of A_at_nodes") from None
    return flat, hh.reshape(-1, 1, 1), (*batch, n, n)


def _comm(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return x @ y - y @ x


def magnus6_nodes(t_start_s=0.0, h_s=1.0) -> np.ndarray:
    """Times of the three Gauss–Legendre nodes of Magnus-6 steps ``[t_start, t_start + h]``.

    Parameters
    ----------
    t_start_s : float or array_like
        Start time(s) of the steps (s).
    h_s : float or array_like
        Step length(s) (s), broadcasting against ``t_start_s``.

    Returns
    -------
    ndarray, shape ``(*broadcast(t_start_s, h_s).shape, 3)``
        ``t_start + c_j h`` (s); with the defaults, the nodes ``c_j`` on ``[0, 1]``.
    """
    t = np.asarray(t_start_s, dtype=float)
    h = np.asarray(h_s, dtype=float)
    return t[..., None] + h[..., None] * MAGNUS6_NODES


def magnus6_exponent(A_at_nodes, h_s) -> np.ndarray:
    """Sixth-order Magnus exponent ``Omega`` of a stack of steps (commutator form).

    Parameters
    ----------
    A_at_nodes : array_like, shape (..., 3, n, n)
        ``A`` (1/s) at the nodes :func:`magnus6_nodes` of each step, in node order.
    h_s : float or array_like
        Step length (s), a scalar or an array broadcasting against the leading axes ``...``.

    Returns
    -------
    ndarray, shape (..., n, n)
        ``Omega`` (dimensionless), ``Phi(t + h_s, t) = exp(Omega) + O((h_s ||A||)^7)``.

    Raises
    ------
    ConfigError
        ``A_at_nodes`` not of shape ``(..., 3, n, n)`` or ``h_s`` not broadcasting.
    """
    Av, hh, shape = _flatten(_check_nodes(A_at_nodes, 3, "magnus6_exponent"), h_s)
    A1, A2, A3 = Av[:, 0], Av[:, 1], Av[:, 2]
    a1 = hh * A2
    a2 = (_SQ15 / 3.0) * hh * (A3 - A1)
    a3 = (10.0 / 3.0) * hh * (A3 - 2.0 * A2 + A1)
    C1 = _comm(a1, a2)
    C2 = (-1.0 / 60.0) * _comm(a1, 2.0 * a3 + C1)
    Om = a1 + a3 / 12.0 + (1.0 / 240.0) * _comm(-20.0 * a1 - a3 + C1, a2 + C2)
    return Om.reshape(shape)


def magnus4_exponent(A_at_nodes, h_s) -> np.ndarray:
    """Fourth-order Magnus exponent from ``A`` at the two nodes :data:`MAGNUS4_NODES`.

    Parameters
    ----------
    A_at_nodes : array_like, shape (..., 2, n, n)
        ``A`` (1/s) at ``t + c_j h_s``, ``c = 1/2 -+ sqrt(3)/6``.
    h_s : float or array_like
        Step length (s), broadcasting against the leading axes.

    Returns
    -------
    ndarray, shape (..., n, n)
        ``Omega`` (dimensionless), local error ``O((h_s ||A||)^5)``.
    """
    Av, hh, shape = _flatten(_check_nodes(A_at_nodes, 2, "magnus4_exponent"), h_s)
    A1, A2 = Av[:, 0], Av[:, 1]
    Om = 0.5 * hh * (A1 + A2) + (math.sqrt(3.0) / 12.0) * hh * hh * _comm(A2, A1)
    return Om.reshape(shape)


def magnus6_step(A_at_nodes, h_s) -> np.ndarray:
    """Transition matrices ``exp(Omega)`` of a stack of Magnus-6 steps.

    Parameters
    ----------
    A_at_nodes : array_like, shape (..., 3, n, n)
        ``A`` (1/s) at the nodes :func:`magnus6_nodes` of each step.
    h_s : float or array_like
        Step length (s), broadcasting against the leading axes.

    Returns
    -------
    ndarray, shape (..., n, n)
        ``Phi(t + h_s, t)`` (dimensionless) of each step; for a constant ``A`` exactly
        ``expm(h_s A)`` (to the accuracy of the Padé-13 exponential).
    """
    Om = magnus6_exponent(A_at_nodes, h_s)
    n = Om.shape[-1]
    return expm_batch(Om.reshape(-1, n, n)).reshape(Om.shape)


def transition_product(steps: np.ndarray) -> np.ndarray:
    """Ordered product of consecutive transition matrices, later steps on the left.

    Parameters
    ----------
    steps : ndarray, shape (..., M, n, n)
        ``steps[..., j, :, :] = Phi(t_{j+1}, t_j)`` (dimensionless), ``M >= 1``.

    Returns
    -------
    ndarray, shape (..., n, n)
        ``Phi(t_M, t_0) = steps[..., M-1] @ ... @ steps[..., 0]``; overflow gives ``inf``/``nan``
        silently (callers check finiteness).
    """
    steps = np.asarray(steps, dtype=float)
    if steps.ndim < 3 or steps.shape[-3] < 1:
        raise ConfigError(f"steps must have shape (..., M, n, n) with M >= 1, got {steps.shape}")
    # pairwise (tree) reduction: log2(M) batched products instead of M - 1 sequential ones, and a
    # rounding error that grows like log2(M) rather than M
    out = steps
    with np.errstate(over="ignore", invalid="ignore", under="ignore"):
        while out.shape[-3] > 1:
            odd = out.shape[-3] % 2
            paired = out[..., 1::2, :, :] @ out[..., 0:out.shape[-3] - odd:2, :, :]
            out = np.concatenate([paired, out[..., -1:, :, :]], axis=-3) if odd else paired
    return out[..., 0, :, :].copy()
