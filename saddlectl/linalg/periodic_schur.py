"""Real periodic Schur decomposition of a cyclic matrix product, computed without forming it.

For square real factors ``A[0], ..., A[K-1]`` (all ``n x n``) the *cyclic product at position k* is

    M_k = A[k-1] @ ... @ A[0] @ A[K-1] @ ... @ A[k],        M_0 = A[K-1] @ ... @ A[1] @ A[0].

The real periodic Schur form (Bojanczyk, Golub & Van Dooren 1992; Kressner 2004, ch. 3) consists of
orthogonal ``Q[0], ..., Q[K-1]`` (cyclic: ``Q[K] = Q[0]``) such that

    T[k] = Q[(k+1) % K].T @ A[k] @ Q[k]

is upper triangular for ``k = 0, ..., K-2`` and quasi upper triangular (1x1 and 2x2 diagonal blocks,
the 2x2 blocks carrying complex-conjugate pairs) for ``k = K-1``. Then
``M_k = Q[k] @ (T[k-1] ... T[0] T[K-1] ... T[k]) @ Q[k].T`` and the eigenvalues of every ``M_k`` are
read off the diagonal blocks: a 1x1 block gives ``prod_k T[k][i, i]``, a 2x2 block gives the
eigenvalues of the product of the 2x2 diagonal blocks. Moduli are returned as *logarithms*
(sums of ``log|T[k][i, i]|`` and, for complex pairs, half the sum of ``log|det(block)|``), so
eigenvalues far outside the floating-point range (``exp(-2000)``, ``exp(+900)``) keep full relative
accuracy.

Algorithm: periodic Hessenberg reduction (Householder reflections, column by column,
``O(K n^3)``), then periodic QR iterations with implicit Francis double shifts (exceptional
shifts every 11 sweeps without deflation). The shifts and the first column of the shift
polynomial (factored form, as in LAPACK's dlahqr) are evaluated from log-scaled partial
products, so nothing over/underflows whatever the spread of the eigenvalues. Deflation happens
on negligible subdiagonal entries of the quasi-triangular factor. 2x2 blocks with a real pair
are split by single-shift periodic QR steps. The sequential kernels are compiled with numba on
first use (``cache=True``: ~15-20 s CPU of compilation once per fresh checkout, ~0.5 s to load
from the on-disk cache afterwards).

Reordering moves selected diagonal blocks to the top by swapping adjacent blocks with the direct
method of Granat, Kågström & Kressner (BIT 47, 2007, "Computing periodic deflating subspaces
associated with a specified set of eigenvalues"): the periodic Sylvester equation of the two
blocks is solved as one sparse cyclic system (SuperLU, partial pivoting), the swap
transformations are orthogonal QR factors, and each swap is accepted only if the residual of the
new block-triangular form is negligible and the eigenvalues of the swapped blocks are preserved;
otherwise :class:`saddlectl.errors.SolverError` is raised (nearly equal eigenvalues in the two
blocks, where the invariant subspace is ill-conditioned).

Accuracy: the decomposition is backward stable factor by factor (each ``T[k]`` is the exact form
of ``A[k] + E[k]`` with ``||E[k]|| ~ eps ||A[k]||``). Eigenvalues are therefore accurate whenever
they are well conditioned with respect to such factorwise perturbations -- in particular their
log-moduli keep full relative accuracy when the product spans far more than ``1/eps`` -- but
not when single factors are themselves numerically singular (condition ``> 1/eps``): there no
normwise stable method can resolve the smallest eigenvalues.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from saddlectl.errors import ConfigError, SolverError, SolverStatus
from saddlectl.linalg import periodic_kernels as _kern

__all__ = [
    "PeriodicSchur",
    "invariant_subspace",
    "periodic_eigvals",
    "periodic_hessenberg",
    "periodic_schur",
    "reorder_periodic_schur",
]

Selector = str | np.ndarray | Sequence[bool] | Callable[[np.ndarray, np.ndarray], np.ndarray]

_EPS = float(np.finfo(float).eps)
#: a swap is accepted if every factor's new subdiagonal block is below this times its window norm
_SWAP_TOL = 1e3 * _EPS


@dataclass(frozen=True, eq=False)
class PeriodicSchur:
    """Real periodic Schur form ``T[k] = Q[(k+1) % K].T @ A[k] @ Q[k]`` of a cyclic product.

    Attributes
    ----------
    T : ndarray, shape (K, n, n)
        Factors of the Schur form. ``T[k]`` is upper triangular for ``k < K-1``; ``T[K-1]`` (see
        :attr:`quasi_index`) is quasi upper triangular. Entries below the (block) diagonal are
        exact zeros.
    Q : ndarray, shape (K, n, n)
        Orthogonal transformations; ``Q[k]`` acts at cyclic position ``k`` (``Q[K] == Q[0]``).
    block_starts : ndarray of int, shape (nb,)
        First row of each diagonal block, increasing.
    block_sizes : ndarray of int, shape (nb,)
        Size (1 or 2) of each diagonal block. A 2x2 block normally holds a complex-conjugate
        pair; it holds a real pair only if that pair could not be split (nearly defective
        eigenvalue, e.g. a Jordan block).
    log_abs : ndarray, shape (n,)
        ``log|lambda_i|`` of the eigenvalues of the product, in diagonal order (dimensionless,
        natural log). ``-inf`` for an exactly zero eigenvalue.
    arg : ndarray, shape (n,)
        Argument of each eigenvalue in ``(-pi, pi]`` (rad); a complex pair is stored with the
        positive argument first.
    n_selected : int or None
        After :func:`reorder_periodic_schur`: number of selected eigenvalues, which occupy the
        leading rows (``None`` for an unordered form).
    """

    T: np.ndarray
    Q: np.ndarray
    block_starts: np.ndarray
    block_sizes: np.ndarray
    log_abs: np.ndarray
    arg: np.ndarray
    n_selected: int | None = None

    @property
    def K(self) -> int:
        """Number of factors."""
        return int(self.T.shape[0])

    @property
    def n(self) -> int:
        """Matrix dimension."""
        return int(self.T.shape[1])

    @property
    def quasi_index(self) -> int:
        """Index of the quasi-triangular factor (always ``K - 1``)."""
        return self.K - 1

    @property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the product (complex, diagonal order).

        Computed as ``exp(log_abs) * exp(1j * arg)``: an eigenvalue whose modulus is outside the
        double range comes out as ``0`` or ``inf`` (see :attr:`representable`); use
        :attr:`log_abs` and :attr:`arg` in that case.
        """
        with np.errstate(over="ignore", under="ignore", invalid="ignore"):
            mod = np.exp(self.log_abs)
            lam = mod * np.exp(1j * self.arg)
            real = (self.arg == 0.0) | (self.arg == np.pi)
            lam[real] = mod[real] * np.where(self.arg[real] == 0.0, 1.0, -1.0)
        return lam

    @property
    def representable(self) -> np.ndarray:
        """Boolean mask: the modulus is a normal double (neither over- nor underflows)."""
        tiny = np.log(np.finfo(float).tiny)
        huge = np.log(np.finfo(float).max)
        return (self.log_abs > tiny) & (self.log_abs < huge)

    def subspace(self, dim: int, k: int | None = None) -> np.ndarray:
        """Orthonormal basis of the invariant subspace spanned by the leading ``dim`` Schur vectors.

        Parameters
        ----------
        dim : int
            Subspace dimension, ``0 <= dim <= n``; must not split a 2x2 block.
        k : int, optional
            Cyclic position. If omitted the bases at all positions are returned.

        Returns
        -------
        ndarray
            ``Q[k][:, :dim]`` (shape ``(n, dim)``) or ``Q[:, :, :dim]`` (shape ``(K, n, dim)``).
            The column space at position ``k`` is invariant under the cyclic product ``M_k`` and
            ``A[k] @ U[k]`` spans the same space as ``U[(k+1) % K]``.

        Raises
        ------
        ConfigError
            ``dim`` out of range or splitting a 2x2 block.
        """
        dim = int(dim)
        if not 0 <= dim <= self.n:
            raise ConfigError(f"subspace dim={dim} outside [0, {self.n}]")
        inside = (self.block_starts < dim) & (self.block_starts + self.block_sizes > dim)
        if np.any(inside):
            raise ConfigError(f"subspace dim={dim} splits a 2x2 block (complex pair)")
        if k is None:
            return self.Q[:, :, :dim].copy()
        return self.Q[int(k) % self.K][:, :dim].copy()


# --------------------------------------------------------------------------------------------
# helpers


def _as_factors(factors: np.ndarray | Sequence[np.ndarray], check_finite: bool) -> np.ndarray:
    try:
        A = np.array(factors, dtype=float, copy=True)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"factors must be a (K, n, n) real array: {exc}") from None
    if A.ndim == 2:
        A = A[None]
    if A.ndim != 3 or A.shape[1] != A.shape[2] or A.shape[0] < 1 or A.shape[1] < 1:
        raise ConfigError(f"factors must have shape (K, n, n) with K, n >= 1, got {A.shape}")
    if check_finite and not np.all(np.isfinite(A)):
        raise ConfigError("factors contain nan or inf")
    return np.ascontiguousarray(A)


def _pow2_scale(A: np.ndarray) -> np.ndarray:
    """Exponents e_k such that A[k] * 2**-e_k has max |entry| in [0.5, 1) (0 for zero factors)."""
    mx = np.abs(A).reshape(A.shape[0], -1).max(axis=1)
    _, e = np.frexp(mx)
    return np.where(mx > 0, e, 0).astype(int)


def _blocks_from_sizes(sizes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    starts, bsz = [], []
    i = 0
    n = len(sizes)
    while i < n:
        s = int(sizes[i]) if sizes[i] in (1, 2) else 1
        starts.append(i)
        bsz.append(s)
        i += s
    return np.array(starts, dtype=int), np.array(bsz, dtype=int)


def _block_eigs(T: np.ndarray, r: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Log-moduli and arguments of the eigenvalues of diagonal block (r, m) of the product."""
    with np.errstate(divide="ignore"):
        if m == 1:
            d = T[:, r, r]
            la = float(np.sum(np.log(np.abs(d))))
            neg = int(np.count_nonzero(d < 0)) % 2
            return np.array([la]), np.array([np.pi if (neg and np.isfinite(la)) else 0.0])
        B = np.empty((2, 2))
        ls = _kern.block_product(T, r, 2, B)
        mean = 0.5 * (B[0, 0] + B[1, 1])
        p = 0.5 * (B[0, 0] - B[1, 1])
        disc = p * p + B[0, 1] * B[1, 0]
        if disc < 0.0:
            blk = T[:, r : r + 2, r : r + 2]
            dets = blk[:, 0, 0] * blk[:, 1, 1] - blk[:, 0, 1] * blk[:, 1, 0]
            la = 0.5 * float(np.sum(np.log(np.abs(dets))))
            th = float(np.arctan2(np.sqrt(-disc), mean))
            return np.array([la, la]), np.array([th, -th])
        sq = np.sqrt(disc)
        big = mean + np.copysign(sq, mean) if mean != 0.0 else sq
        det = B[0, 0] * B[1, 1] - B[0, 1] * B[1, 0]
        small = det / big if big != 0.0 else 0.0
        mus = np.array([big, small])
        return ls + np.log(np.abs(mus)), np.where(mus < 0, np.pi, 0.0)


def _eigs_from_form(T: np.ndarray, starts: np.ndarray, sizes: np.ndarray):
    n = T.shape[1]
    la = np.empty(n)
    ar = np.empty(n)
    for r, m in zip(starts, sizes, strict=True):
        a, b = _block_eigs(T, int(r), int(m))
        la[r : r + m] = a
        ar[r : r + m] = b
    return la, ar


# --------------------------------------------------------------------------------------------
# public API


def periodic_hessenberg(
    factors: np.ndarray | Sequence[np.ndarray],
) -> tuple[np.ndarray, np.ndarray]:
    """Periodic Hessenberg reduction of ``A[K-1] @ ... @ A[0]``.

    Parameters
    ----------
    factors : array_like, shape (K, n, n)
        Real square factors; ``factors[0]`` is applied first (rightmost in the product).

    Returns
    -------
    H : ndarray, shape (K, n, n)
        ``H[k] = Q[(k+1) % K].T @ A[k] @ Q[k]``, upper triangular for ``k < K-1`` and upper
        Hessenberg for ``k = K-1``.
    Q : ndarray, shape (K, n, n)
        Orthogonal transformations.

    Raises
    ------
    ConfigError
        Factors of the wrong shape or not finite.
    """
    A = _as_factors(factors, True)
    e = _pow2_scale(A)
    T = np.ascontiguousarray(np.ldexp(A, -e[:, None, None]))
    K, n, _ = T.shape
    Q = np.tile(np.eye(n), (K, 1, 1))
    _kern.periodic_hessenberg_inplace(T, Q)
    return np.ldexp(T, e[:, None, None]), Q


def periodic_schur(
    factors: np.ndarray | Sequence[np.ndarray],
    *,
    select: Selector | None = None,
    max_sweeps_per_eig: int = 60,
    check_finite: bool = True,
) -> PeriodicSchur:
    """Real periodic Schur decomposition of the product ``A[K-1] @ ... @ A[1] @ A[0]``.

    The product is never formed. Cost ``O(K n^3)`` for the reduction plus ``O(K n^2)`` per QR
    sweep (typically 2-4 sweeps per eigenvalue); a 6 x 6 product of 400 factors takes a few ms.

    Parameters
    ----------
    factors : array_like, shape (K, n, n)
        Real square factors (``K >= 1``, ``n >= 1``); ``factors[0]`` is applied first.
    select : str, bool array of shape (n,) or callable, optional
        If given, the result is reordered with :func:`reorder_periodic_schur` so that the selected
        eigenvalues come first. See that function for the accepted forms.
    max_sweeps_per_eig : int
        Iteration budget: at most ``max_sweeps_per_eig * n`` periodic QR sweeps in total.
    check_finite : bool
        Reject factors with ``nan``/``inf`` entries.

    Returns
    -------
    PeriodicSchur

    Raises
    ------
    ConfigError
        Factors of the wrong shape, empty, or not finite.
    SolverError
        The QR iterations did not converge within the budget, or a requested reordering was
        numerically unsafe.

    Notes
    -----
    Each factor is first scaled by a power of two (exact) to unit size; the scales are added back
    to the log-moduli. Deflation uses ``|H[i, i-1]| <= eps (|H[i-1, i-1]| + |H[i, i]|)`` on the
    quasi-triangular factor. Exactly singular triangular factors are not deflated specially
    (zero eigenvalues then converge like any other and get ``log_abs = -inf``).
    """
    A = _as_factors(factors, check_finite)
    K, n, _ = A.shape
    e = _pow2_scale(A)
    T = np.ascontiguousarray(np.ldexp(A, -e[:, None, None]))
    Q = np.tile(np.eye(n), (K, 1, 1))
    _kern.periodic_hessenberg_inplace(T, Q)
    status, sizes = _kern.periodic_qr_inplace(T, Q, int(max_sweeps_per_eig) * n)
    if status != 0:
        raise SolverError(
            f"periodic QR did not converge in {max_sweeps_per_eig * n} sweeps (K={K}, n={n})",
            status=SolverStatus.NOT_CONVERGED
        )
    starts, bsz = _blocks_from_sizes(sizes)
    la, ar = _eigs_from_form(T, starts, bsz)
    la = la + float(np.sum(e)) * np.log(2.0)
    T = np.ldexp(T, e[:, None, None])
    out = PeriodicSchur(T=T, Q=Q, block_starts=starts, block_sizes=bsz, log_abs=la, arg=ar)
    if select is not None:
        out = reorder_periodic_schur(out, select)
    return out


def _selection_mask(schur: PeriodicSchur, select: Selector) -> np.ndarray:
    if isinstance(select, str):
        key = select.lower()
        if key in ("inside", "stable", "iuc"):
            mask = schur.log_abs < 0.0
        elif key in ("outside", "unstable", "ouc"):
            mask = schur.log_abs > 0.0
        else:
            raise ConfigError(
                f"unknown select {select!r}; use 'inside', 'outside', mask or callable"
            )
    elif callable(select):
        mask = np.asarray(select(schur.log_abs.copy(), schur.arg.copy()), dtype=bool)
    else:
        mask = np.asarray(select, dtype=bool)
    if mask.shape != (schur.n,):
        raise ConfigError(f"select mask must have shape ({schur.n},), got {mask.shape}")
    return mask


def _swap(T: np.ndarray, Q: np.ndarray, r: int, p: int, q: int) -> None:
    """Swap adjacent diagonal blocks (r, p) and (r + p, q) of a periodic Schur form in place.

    Solves ``A11_k X_k - X_{k+1} A22_k = -A12_k`` (cyclic) for the invariant subspace
    ``[X_k; I]`` of the lower block, then applies ``Z_k = qr([X_k; I])`` at every position.
    """
    K = T.shape[0]
    m = p + q
    W = slice(r, r + m)
    A11 = T[:, r : r + p, r : r + p]
    A12 = T[:, r : r + p, r + p : r + m]
    A22 = T[:, r + p : r + m, r + p : r + m]
    pq = p * q
    # row scaling per factor (equations of very different size are common)
    sc = np.maximum(np.abs(T[:, W, W]).reshape(K, -1).max(axis=1), np.finfo(float).tiny)
    Ip = np.eye(p)
    Iq = np.eye(q)
    D = np.einsum("ab,kij->kaibj", Iq, A11).reshape(K, pq, pq) / sc[:, None, None]
    E = -np.einsum("kba,ij->kaibj", A22, Ip).reshape(K, pq, pq) / sc[:, None, None]
    rhs = (-A12.transpose(0, 2, 1).reshape(K, pq) / sc[:, None]).ravel()  # column-major vec
    rows = np.arange(K)[:, None, None] * pq + np.arange(pq)[None, :, None]
    cols_d = np.arange(K)[:, None, None] * pq + np.arange(pq)[None, None, :]
    cols_e = ((np.arange(K) + 1) % K)[:, None, None] * pq + np.arange(pq)[None, None, :]
    rr = np.broadcast_to(rows, (K, pq, pq))
    data = np.concatenate([D.ravel(), E.ravel()])
    ii = np.concatenate([rr.ravel(), rr.ravel()])
    jj = np.concatenate(
        [np.broadcast_to(cols_d, (K, pq, pq)).ravel(), np.broadcast_to(cols_e, (K, pq, pq)).ravel()]
    )
    Msys = sp.csc_matrix((data, (ii, jj)), shape=(K * pq, K * pq))
    try:
        lu = spla.splu(Msys, permc_spec="NATURAL", diag_pivot_thresh=1.0)
        xs = lu.solve(rhs)
    except RuntimeError as exc:  # exactly singular: common eigenvalue
        raise SolverError(f"block swap at row {r}: periodic Sylvester equation singular",
                          status=SolverStatus.ILL_POSED) from exc
    if not np.all(np.isfinite(xs)):
        raise SolverError(f"block swap at row {r}: periodic Sylvester solution not finite",
                          status=SolverStatus.NONFINITE)
    X = xs.reshape(K, q, p).transpose(0, 2, 1)  # (K, p, q)
    Y = np.concatenate([X, np.broadcast_to(Iq, (K, q, q))], axis=1)  # (K, m, q)
    Z, _ = np.linalg.qr(Y, mode="complete")  # (K, m, m)
    Zn = np.roll(Z, -1, axis=0)  # Z_{k+1}
    old_la = np.concatenate([_block_eigs(T, r, p)[0], _block_eigs(T, r + p, q)[0]])
    Tn = T.copy()
    Tn[:, W, r:] = np.matmul(Zn.transpose(0, 2, 1), Tn[:, W, r:])
    Tn[:, : r + m, W] = np.matmul(Tn[:, : r + m, W], Z)
    E21 = Tn[:, r + q : r + m, r : r + q]
    wnorm = np.linalg.norm(T[:, W, W].reshape(K, -1), axis=1)
    resid = np.linalg.norm(E21.reshape(K, -1), axis=1)
    worst = float(np.max(resid / np.maximum(wnorm, np.finfo(float).tiny)))
    if not worst <= _SWAP_TOL:
        raise SolverError(
            f"block swap at row {r} rejected: relative residual {worst:.2e} > {_SWAP_TOL:.1e} "
            "(eigenvalues of the two blocks too close for a reliable reordering)",
            status=SolverStatus.ILL_POSED
        )
    Tn[:, r + q : r + m, r : r + q] = 0.0
    Qn = Q.copy()
    Qn[:, :, W] = np.matmul(Q[:, :, W], Z)
    Tn = np.ascontiguousarray(Tn)
    Qn = np.ascontiguousarray(Qn)
    # restore triangularity inside the new 2x2 blocks of the triangular factors (and split a
    # real pair if possible)
    for start, size in ((r, q), (r + q, p)):
        if size == 2:
            _kern.standardize_2x2(Tn, Qn, start)
    new_la = np.concatenate(
        [np.sort(_block_eigs(Tn, r, q)[0]), np.sort(_block_eigs(Tn, r + q, p)[0])]
    )
    ref = np.concatenate([np.sort(old_la[p:]), np.sort(old_la[:p])])
    # sanity check of the eigenvalues against their factorwise sensitivity: a backward error of
    # ~tol ||W_k|| in factor k moves log|lambda| by about tol ||W_k|| / (smallest diagonal of W_k)
    d = np.abs(np.diagonal(Tn[:, W, W], axis1=1, axis2=2))
    sens = np.sum(wnorm / np.maximum(d.min(axis=1), np.finfo(float).tiny))
    la_tol = 1e-10 * np.maximum(1.0, np.abs(ref)) + 10.0 * _SWAP_TOL * sens
    if not np.all(np.abs(new_la - ref) <= la_tol):
        raise SolverError(
            f"block swap at row {r} rejected: eigenvalue log-moduli changed from {ref} to {new_la}",
            status=SolverStatus.ILL_POSED
        )
    T[...] = Tn
    Q[...] = Qn


def _blocks_of(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal block structure from the exact zeros on the subdiagonal of T[K-1]."""
    n = T.shape[1]
    sub = np.diagonal(T[-1], offset=-1)
    sizes = np.zeros(n, dtype=int)
    i = 0
    while i < n:
        if i + 1 < n and sub[i] != 0.0:
            sizes[i] = 2
            i += 2
        else:
            sizes[i] = 1
            i += 1
    return _blocks_from_sizes(sizes)


def reorder_periodic_schur(schur: PeriodicSchur, select: Selector) -> PeriodicSchur:
    """Reorder a periodic Schur form so that the selected eigenvalues come first.

    Parameters
    ----------
    schur : PeriodicSchur
        Result of :func:`periodic_schur`.
    select : str, bool array of shape (n,) or callable
        ``"inside"`` / ``"stable"``: ``log_abs < 0`` (strictly inside the unit circle);
        ``"outside"`` / ``"unstable"``: ``log_abs > 0``; a boolean mask over the eigenvalues in
        the *current* diagonal order of ``schur``; or a callable ``f(log_abs, arg) -> bool mask``.
        A 2x2 block is selected if any of its two eigenvalues is. Relative order within the
        selected and within the unselected group is kept.

    Returns
    -------
    PeriodicSchur
        New form (the input is not modified) with ``n_selected`` set; ``result.subspace(s)``
        with ``s = result.n_selected`` is an orthonormal basis of the selected invariant
        subspace at every cyclic position.

    Raises
    ------
    ConfigError
        Bad ``select``.
    SolverError
        A swap of two adjacent blocks was rejected by the stability test (eigenvalues of the two
        blocks too close for the subspace to be computed reliably).

    Notes
    -----
    Adjacent blocks are swapped with the direct method of Granat, Kågström & Kressner: the
    periodic Sylvester equation ``A11_k X_k - X_{k+1} A22_k = -A12_k`` (``K p q`` unknowns) is
    solved as one sparse cyclic system by LU with partial pivoting (SuperLU), and
    ``Z_k = qr([X_k; I])`` is applied at every position. A swap is accepted if every factor's new
    subdiagonal block is below ``1e3 eps`` times the factor's window norm (normwise backward
    stability) and, as a sanity check, the swapped blocks keep their eigenvalue log-moduli up to
    their estimated factorwise sensitivity. Cost per swap ``O(K)`` with a sizeable
    constant (sparse LU of size up to ``4K``): ~1-10 ms for K = 400.
    """
    mask = _selection_mask(schur, select)
    n = schur.n
    e = _pow2_scale(schur.T)
    T = np.ascontiguousarray(np.ldexp(schur.T, -e[:, None, None]))
    Q = np.ascontiguousarray(schur.Q.copy())
    sel_row = np.zeros(n, dtype=bool)
    for r, m in zip(schur.block_starts, schur.block_sizes, strict=True):
        sel_row[r : r + m] = bool(np.any(mask[r : r + m]))
    for _ in range(n * n + 1):
        starts, sizes = _blocks_of(T)
        bsel = sel_row[starts]
        unsel = np.flatnonzero(~bsel)
        if unsel.size == 0:
            break
        later = np.flatnonzero(bsel[unsel[0] :])
        if later.size == 0:
            break
        b = unsel[0] + later[0]  # first selected block below the first unselected one
        r, p, q = int(starts[b - 1]), int(sizes[b - 1]), int(sizes[b])
        _swap(T, Q, r, p, q)
        sel_row[r : r + q] = True
        sel_row[r + q : r + p + q] = False
    else:  # pragma: no cover - the loop always terminates well before
        raise SolverError("reordering did not terminate", status=SolverStatus.NOT_CONVERGED)
    starts, sizes = _blocks_of(T)
    la, ar = _eigs_from_form(T, starts, sizes)
    la = la + float(np.sum(e)) * np.log(2.0)
    return replace(
        schur,
        T=np.ldexp(T, e[:, None, None]),
        Q=Q,
        block_starts=starts,
        block_sizes=sizes,
        log_abs=la,
        arg=ar,
        n_selected=int(np.count_nonzero(sel_row)),
    )


def invariant_subspace(
    factors: np.ndarray | Sequence[np.ndarray] | PeriodicSchur,
    select: Selector = "inside",
) -> tuple[np.ndarray, PeriodicSchur]:
    """Orthonormal bases of a selected invariant subspace of the cyclic product, at every position.

    Parameters
    ----------
    factors : array_like of shape (K, n, n), or PeriodicSchur
        The factors, or an already computed Schur form of them.
    select : str, bool array or callable
        As in :func:`reorder_periodic_schur`; default ``"inside"`` (eigenvalues with modulus
        < 1, i.e. the stable subspace of a monodromy matrix). For a symplectic monodromy with
        no eigenvalue on the unit circle this gives the ``n/2``-dimensional stable subspace.

    Returns
    -------
    U : ndarray, shape (K, n, s)
        ``U[k]`` has orthonormal columns spanning the invariant subspace of
        ``M_k = A[k-1] ... A[0] A[K-1] ... A[k]`` belonging to the selected eigenvalues;
        ``A[k] @ U[k] = U[(k+1) % K] @ R_k`` with ``R_k = T[k][:s, :s]``.
    schur : PeriodicSchur
        The reordered Schur form (``U = schur.Q[:, :, :s]``, ``s = schur.n_selected``).

    Raises
    ------
    ConfigError, SolverError
        As :func:`periodic_schur` and :func:`reorder_periodic_schur`.
    """
    ps = factors if isinstance(factors, PeriodicSchur) else periodic_schur(factors)
    ps = reorder_periodic_schur(ps, select)
    assert ps.n_selected is not None
    return ps.subspace(ps.n_selected), ps


def periodic_eigvals(factors: np.ndarray | Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Log-moduli and arguments of the eigenvalues of ``A[K-1] @ ... @ A[0]`` (no product formed).

    Parameters
    ----------
    factors : array_like, shape (K, n, n)
        Real square factors; ``factors[0]`` is applied first.

    Returns
    -------
    log_abs : ndarray, shape (n,)
        ``log|lambda|`` in diagonal order of the Schur form.
    arg : ndarray, shape (n,)
        Arguments in ``(-pi, pi]`` (rad).
    """
    ps = periodic_schur(factors)
    return ps.log_abs, ps.arg
