"""Building blocks shared by the periodic Riccati solvers (:mod:`saddlectl.control.riccati`).

Argument checks, and the step from a collapsed monodromy pencil to the stabilising solution: the
stable deflating subspace ``span [U1; U2]`` of ``Fc - lambda Ec`` by the reordered QZ decomposition
(:func:`scipy.linalg.ordqz`), ``X = U2 U1^-1`` (:func:`node_solution`, with one symplectic
rescaling retry when ``U1`` is ill-conditioned), and the exact linear-fractional (Möbius)
propagation of ``X`` by a Hamiltonian transition matrix (:func:`mobius`). ``X`` is in units of
the cost per squared state unit (or of a covariance for the filter forms).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.linalg as sla

from saddlectl.errors import ConfigError, SolverError, SolverStatus
from saddlectl.linalg.symmetric import symmetrize

__all__ = [
    "EPS",
    "METHODS",
    "as_matrix",
    "check_options",
    "fnorm",
    "match_text",
    "mobius",
    "node_solution",
    "stable_subspace",
    "sym",
    "x_from_subspace",
]

#: machine epsilon of float64 (tolerances are multiples of it)
EPS = float(np.finfo(float).eps)
#: the ``method`` values of :func:`~saddlectl.control.riccati.periodic_care` and ``periodic_dare``
METHODS = ("auto", "collapse", "collapse-propagate")


def as_matrix(value: Any, name: str, where: str) -> np.ndarray:
    """``value`` as a finite real 2-D array (a scalar becomes ``1 x 1``), else :class:`ConfigError`.

    ``name`` and ``where`` (e.g. ``" at t = 0.1 s"``) go into the message.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}{where} is not a real numeric array: {exc}") from exc
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    if arr.ndim != 2:
        raise ConfigError(f"{name}{where} must be a 2-D array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}{where} contains non-finite values")
    return arr


def match_text(parts: list[str]) -> str:
    """``"A and R"``: the names a mismatched shape has to agree with, for messages."""
    return " and ".join(parts)


def check_options(options: dict[str, Any], defaults: dict[str, Any], func: str) -> dict:
    """``defaults`` updated by ``options``; :class:`ConfigError` naming any unknown key."""
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        raise ConfigError(
            f"{func}: unknown option(s) {unknown}; allowed are {sorted(defaults)}"
        )
    return {**defaults, **options}


def fnorm(a: np.ndarray, axis: tuple[int, int] = (-2, -1)) -> np.ndarray:
    """Frobenius norms of a stack of matrices (over ``axis``)."""
    return np.sqrt(np.sum(np.abs(a) ** 2, axis=axis))


sym = symmetrize  # the name the Riccati modules use


def stable_subspace(
    Fc: np.ndarray, Ec: np.ndarray, n: int, where: str, boundary_tol: float
) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal basis of the stable deflating subspace of ``Fc - lambda Ec``.

    Returns ``(U, eigenvalues)`` with ``U`` of shape ``(2n, n)``; raises :class:`SolverError` if
    there are not exactly ``n`` eigenvalues strictly inside the unit circle.
    """
    def inside(alpha: np.ndarray, beta: np.ndarray) -> np.ndarray:
        return np.abs(alpha) < np.abs(beta)

    try:
        _, _, alpha, beta, _, Z = sla.ordqz(Fc, Ec, sort=inside, output="real")
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise SolverError(
            f"QZ decomposition of the collapsed pencil at {where} failed: {exc}",
            status=SolverStatus.NOT_CONVERGED
        ) from exc
    mod_a = np.abs(alpha)
    mod_b = np.abs(beta)
    if np.any((mod_a == 0) & (mod_b == 0)) or not np.all(np.isfinite(mod_a + mod_b)):
        raise SolverError(
            f"the collapsed monodromy pencil at {where} is singular (an eigenvalue 0/0): the "
            "Riccati equation is ill-posed",
            status=SolverStatus.ILL_POSED
        )
    with np.errstate(divide="ignore"):
        lam = np.where(mod_b == 0, np.inf, alpha / np.where(mod_b == 0, 1.0, beta))
        loglam = np.abs(np.log(np.abs(lam)))
    close = loglam <= boundary_tol
    if np.any(close):
        worst = float(np.min(loglam))
        raise SolverError(
            f"no stabilising solution: the Hamiltonian/symplectic monodromy at {where} has "
            f"{int(np.sum(close))} eigenvalue(s) on the unit circle (|ln|mu|| = {worst:.2e} "
            f"<= boundary_tol = {boundary_tol:g}); a mode on the stability boundary is "
            "uncontrollable from B or unobservable through Q (not stabilisable / not "
            "detectable on the boundary)",
            status=SolverStatus.ILL_POSED
        )
    n_stable = int(np.sum(mod_a < mod_b))
    if n_stable != n:
        raise SolverError(
            f"no stabilising solution: the monodromy pencil at {where} has {n_stable} stable "
            f"eigenvalues, expected {n}",
            status=SolverStatus.ILL_POSED
        )
    return Z[:, :n], lam


def x_from_subspace(U: np.ndarray, n: int) -> tuple[np.ndarray | None, float, float]:
    """``X = U2 U1^-1`` (symmetrised), ``cond(U1)`` and the relative asymmetry of ``U2 U1^-1``."""
    U1 = U[:n]
    U2 = U[n:]
    c = float(np.linalg.cond(U1)) if n else 1.0
    if not np.isfinite(c) or c > 1.0 / EPS:
        return None, c, math.inf
    X = np.linalg.solve(U1.T, U2.T).T
    nx = np.linalg.norm(X)
    asym = float(np.linalg.norm(X - X.T) / nx) if nx > 0 else 0.0
    return sym(X), c, asym


def node_solution(Fc: np.ndarray, Ec: np.ndarray, n: int, where: str, boundary_tol: float,
                   cond_max: float) -> tuple[np.ndarray, float, float, np.ndarray]:
    """Stabilising ``X`` at one node from its collapsed monodromy pencil ``Fc - lambda Ec``.

    If ``U1`` is ill-conditioned (``X`` badly scaled) the QZ step is repeated on the pencil
    right-scaled by ``diag(D, D^-1)``, ``D = 2^round(-log2(diag|X|)/2)`` from the first pass
    (symplectic, exact in floating point), which makes the scaled ``X`` have a unit diagonal;
    the better-conditioned result is kept. Returns ``(X, cond(U1), asymmetry, eigenvalues)``.
    """
    U, lam = stable_subspace(Fc, Ec, n, where, boundary_tol)
    X, c, asym = x_from_subspace(U, n)
    if X is not None and c > 10.0:
        dg = np.abs(np.diag(X))
        big = dg > 1e-12 * max(float(dg.max()), np.finfo(float).tiny)
        d = np.where(big, 2.0 ** np.round(-0.5 * np.log2(np.where(big, dg, 1.0))), 1.0)
        if not np.all(d == 1.0):
            Tsc = np.concatenate([d, 1.0 / d])
            try:
                U2, _ = stable_subspace(Fc * Tsc, Ec * Tsc, n, where, boundary_tol)
            except SolverError:
                U2 = None
            if U2 is not None:
                X2, c2, a2 = x_from_subspace(U2, n)
                if X2 is not None and c2 < c:
                    X, c, asym = X2 / (d[:, None] * d[None, :]), c2, a2
    if X is None or c > cond_max:
        raise SolverError(
            f"no stabilising solution: (A, B) is not stabilisable — the stable invariant "
            f"subspace of the Hamiltonian/symplectic monodromy at {where} does not project onto "
            f"the state space (cond(U1) = {c:.2e} > cond_max = {cond_max:.1e}); an unstable "
            "mode is uncontrollable (or nearly so)",
            status=SolverStatus.ILL_POSED
        )
    return X, c, asym, lam


def mobius(Phi: np.ndarray, X: np.ndarray, n: int) -> np.ndarray:
    """``[U1; U2] = Phi [I; X]``, return ``U2 U1^-1`` (symmetrised)."""
    U1 = Phi[..., :n, :n] + Phi[..., :n, n:] @ X
    U2 = Phi[..., n:, :n] + Phi[..., n:, n:] @ X
    return sym(np.swapaxes(np.linalg.solve(np.swapaxes(U1, -1, -2), np.swapaxes(U2, -1, -2)),
                            -1, -2))
