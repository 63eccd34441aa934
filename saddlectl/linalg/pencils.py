"""Products of matrix pencils ``E_k z_{k+1} = F_k z_k`` collapsed without inverting anything.

A cyclic product ``Phi_{N-1} ... Phi_0``, ``Phi_k = E_k^-1 F_k``, is represented by one pencil
``(Ec, Fc)`` with ``Ec^-1 Fc`` equal to it, computed by orthogonal transformations (P. Benner and
R. Byers, "Evaluating products of matrix pencils and collapsing matrix products", Numer. Linear
Algebra Appl. 8 (2001) 357–380), so singular or badly conditioned ``E_k`` are harmless. After every
step the rows of the accumulated ``[E, F]`` are re-orthonormalised (a left multiplication, so the
relation is unchanged): without it the collapsed pencil loses the slow modes completely as soon as
the product spans more than ``1/eps``; with orthonormal rows it stays a well-scaled basis of the
graph ``{(z_0, z_N)}`` of the product. Used by the periodic Riccati solvers
(:mod:`saddlectl.control.riccati`). All quantities are dimensionless matrices.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg as sla

from saddlectl.errors import SolverError, SolverStatus

__all__ = ["collapse_all_starts", "collapse_pencils", "orthonormalize_rows", "pencil_eigvals"]


def orthonormalize_rows(accE: np.ndarray, accF: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Replace the pencil ``(E, F)`` by ``P (E, F)`` with orthonormal rows of ``[E, F]``.

    Left multiplication by an invertible ``P`` does not change the relation ``E z' = F z``;
    orthonormal rows keep it a well-conditioned representation of the graph subspace
    ``{(z, z')}``. Without this, a product with a dynamic range beyond ``1/eps`` (fast and slow
    modes over one period) loses its slow eigen-directions to rounding.
    """
    dE = accE.shape[-1]
    M = np.concatenate([accE, accF], axis=-1)
    Qm, _ = np.linalg.qr(np.swapaxes(M, -1, -2))
    Mo = np.swapaxes(Qm, -1, -2)
    return Mo[..., :dE], Mo[..., dE:]


def collapse_all_starts(E: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Collapse the cyclic products of square pencils for every starting index at once.

    Pencil ``k`` is ``E[k] z_{k+1} = F[k] z_k``. Returns ``(Ec, Fc)`` with
    ``Ec[s]^-1 Fc[s] = Phi_{s-1} ... Phi_0 Phi_{N-1} ... Phi_s`` where
    ``Phi_k = E[k]^-1 F[k]`` (Benner & Byers 2001), without inverting anything. After every
    step the rows of ``[Ec, Fc]`` are re-orthonormalised (:func:`orthonormalize_rows`).
    """
    N, d, _ = E.shape
    accE, accF = orthonormalize_rows(E, F)
    for j in range(1, N):
        En = np.roll(E, -j, axis=0)
        Fn = np.roll(F, -j, axis=0)
        S = np.concatenate([accE, Fn], axis=1)  # (N, 2d, d)
        Qf, _ = np.linalg.qr(S, mode="complete")
        Nl = np.swapaxes(Qf[:, :, d:], 1, 2)  # (N, d, 2d), rows orthogonal to range(S)
        accE, accF = orthonormalize_rows(-Nl[:, :, d:] @ En, Nl[:, :, :d] @ accF)
    return accE, accF


def collapse_pencils(E: Sequence[np.ndarray], F: Sequence[np.ndarray], start: int = 0):
    """Collapse the cyclic product of (possibly rectangular) pencils starting at ``start``.

    Pencil ``k``: ``E[k] z_{k+1} = F[k] z_k`` with ``E[k]`` of shape ``(r_k, d_{k+1})`` and
    ``F[k]`` of shape ``(r_k, d_k)``, ``r_k >= d_{k+1}``. Returns a pencil ``(Ec, Fc)`` with
    ``Ec z_{start+N} = Fc z_start`` (square when ``sum_k (r_k - d_{k+1}) = d_start``).
    """
    N = len(E)
    accE, accF = orthonormalize_rows(np.array(E[start], dtype=float), np.array(F[start], dtype=float))
    for j in range(1, N):
        i = (start + j) % N
        S = np.vstack([accE, F[i]])
        d = S.shape[1]
        if S.shape[0] <= d:
            raise SolverError("pencil product collapse: too few equations (singular pencil)",
                              status=SolverStatus.ILL_POSED)
        Qf, _ = np.linalg.qr(S, mode="complete")
        Nl = Qf[:, d:].T
        r = accE.shape[0]
        Y = Nl[:, :r]
        Xm = -Nl[:, r:]
        accE, accF = orthonormalize_rows(Xm @ E[i], Y @ accF)
    return accE, accF


def pencil_eigvals(Fc: np.ndarray, Ec: np.ndarray) -> np.ndarray:
    """Eigenvalues ``lambda`` of the pencil, ``Fc v = lambda Ec v``, by decreasing modulus (``inf`` where
    ``Ec`` is singular along ``v``): the eigenvalues of ``Ec^-1 Fc``."""
    alpha, beta = sla.eigvals(Fc, Ec, homogeneous_eigvals=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = alpha / beta
    lam = np.where(np.abs(beta) == 0, np.inf, lam)
    return lam[np.argsort(-np.abs(lam))]
