"""Periodic discrete-time Riccati equation (periodic DARE): :func:`periodic_dare`.

Control form, ``k = 0 .. N-1`` and ``X_N = X_0``::

    X_k = Q_k + A_k' X_{k+1} A_k - A_k' X_{k+1} B_k (R_k + B_k' X_{k+1} B_k)^-1 B_k' X_{k+1} A_k,

filter form: the one-step predictor Kalman filter covariance (see :func:`periodic_dare`).

Method (discrete time)
----------------------
The periodic symplectic pencils ``E_k z_{k+1} = F_k z_k`` of the extended (``u``-containing)
formulation, with ``u_k`` eliminated by an orthogonal compression of ``[-B_k; 0; R_k]`` (no
``R^-1`` is formed, so a badly conditioned or singular ``R`` is fine as long as
``R_k + B_k' X_{k+1} B_k`` is positive definite), collapsed and ordered as above (Benner & Byers
2001; the extended pencil is the periodic version of T. Pappas, A. J. Laub and N. R. Sandell,
IEEE TAC 25 (1980) 631–641, as in J. J. Hench and A. J. Laub, IEEE TAC 39 (1994) 1197–1210).
The state dimension may vary with ``k`` (rectangular pencils collapse the same way); the constant
balancing is then skipped.

Accuracy: ``X`` is typically accurate to ``1e-12``–``1e-15`` relative (see
``tests/test_riccati.py``), degrading like ``eps / sep`` when closed-loop multipliers approach the
unit circle. ``X`` is in units of the cost per squared state unit, ``K`` in input units per state
unit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from saddlectl.control.riccati.common import (
    EPS,
    METHODS,
    as_matrix,
    check_options,
    match_text,
    node_solution,
    sym,
)
from saddlectl.errors import ConfigError, SolverError, SolverStatus
from saddlectl.linalg.balance import balancing_scales
from saddlectl.linalg.pencils import collapse_all_starts, collapse_pencils, pencil_eigvals

__all__ = ["PeriodicDareSolution", "PeriodicSequence", "periodic_dare"]

_DARE_DEFAULTS: dict[str, Any] = {
    "boundary_tol": 1e-10,
    "cond_max": 1e14,
    "symmetry_rtol": 1e-8,
    "auto_collapse_max": 256,
    "balance": True,
}


def _grid(mats: list[np.ndarray]) -> np.ndarray | tuple[np.ndarray, ...]:
    """Stack the per-step matrices when they all have one shape, else keep them as a tuple."""
    if len({m.shape for m in mats}) == 1:
        return np.stack(mats)
    return tuple(mats)


class PeriodicSequence:
    """The values ``X_0 .. X_{N-1}`` of an ``N``-periodic matrix sequence, called with a step index.

    ``seq(k)`` is ``X_{k mod N}`` for any integer ``k`` (an integer array gives the stacked
    values when all steps have one shape); the node array is the ``*_grid`` attribute of the
    solution.

    Parameters
    ----------
    grid : ndarray, shape (N, ...), or tuple of N ndarray
        The values (units of the quantity).
    name : str
        Attribute name, for messages.
    """

    def __init__(self, grid, name: str):
        self.grid = grid
        self.name = name

    def __call__(self, k) -> np.ndarray:
        N = len(self.grid)
        ks = np.asarray(k)
        if ks.dtype.kind not in "iu":
            if ks.dtype.kind != "f" or not np.all(np.isfinite(ks)) or np.any(ks != np.round(ks)):
                raise ConfigError(f"{self.name}(k): k must be an integer step index, got {k!r}")
            ks = ks.astype(int)
        ks = np.mod(ks, N)
        if ks.ndim == 0:
            return self.grid[int(ks)]
        if isinstance(self.grid, np.ndarray):
            return self.grid[ks]
        return tuple(self.grid[int(i)] for i in ks.ravel())

    def __repr__(self) -> str:
        return f"PeriodicSequence({self.name}, N={len(self.grid)})"


@dataclass(frozen=True)
class PeriodicDareSolution:
    """Periodic stabilising solution of a discrete-time periodic Riccati equation.

    The solution, like :class:`~saddlectl.control.riccati.care.PeriodicCareSolution`, is a
    callable of the time (here the step index ``k``, any integer, read modulo ``N``) plus node
    arrays: ``X(k)``, ``K(k)`` (``L(k)``), ``M(k)`` and ``X_grid``, ``K_grid``, ``M_grid``.

    Attributes
    ----------
    kind : {"control", "filter"}
        Which recursion was solved (see :func:`periodic_dare`).
    X_grid : ndarray, shape (N, n, n), or tuple of N ndarray
        Control: ``X_0 .. X_{N-1}`` (units of the cost). Filter: the *predicted* (a priori)
        covariances ``P_0 .. P_{N-1}``, ``P_k = Cov(x_k | y_0 .. y_{k-1})`` (squared state
        units). A tuple when the state dimension varies with ``k``.
    K_grid : ndarray, shape (N, m, n) or (N, n, p), or tuple of N ndarray
        Control: ``K_k = (R_k + B_k' X_{k+1} B_k)^-1 B_k' X_{k+1} A_k`` (``u_k = -K_k x_k``).
        Filter: predictor gains ``L_k = A_k P_k C_k' (V_k + C_k P_k C_k')^-1``.
    closed_loop_multipliers : ndarray of complex
        Eigenvalues of ``(A_{N-1} - B_{N-1} K_{N-1}) ... (A_0 - B_0 K_0)`` (control) or of
        ``(A_{N-1} - L_{N-1} C_{N-1}) ... (A_0 - L_0 C_0)`` (filter), computed from the collapsed
        product (never formed explicitly), sorted by decreasing modulus.
    residual : float
        ``max_k ||X_k - Ric_k(X_{k+1})||_F / (||X_k|| + ||Q_k|| + ||A_k' X_{k+1} A_k||)``
        (filter: the same for the forward covariance recursion).
    M_grid : ndarray, shape (N, n, p), tuple of ndarray, or None
        Filter only: measurement-update gains ``M_k = P_k C_k' (V_k + C_k P_k C_k')^-1``
        (``xhat_{k|k} = xhat_{k|k-1} + M_k (y_k - C_k xhat_{k|k-1})``, ``L_k = A_k M_k``).
    method : str
        ``"collapse"`` or ``"collapse-propagate"``.
    info : dict
        ``hamiltonian_eigenvalues`` (eigenvalues of the collapsed symplectic pencil at ``k=0``),
        ``max_cond_U1``, ``max_asymmetry``, ``node_defect``.
    """

    kind: str
    X_grid: np.ndarray | tuple
    K_grid: np.ndarray | tuple
    closed_loop_multipliers: np.ndarray
    residual: float
    M_grid: np.ndarray | tuple | None = None
    method: str = "collapse"
    info: dict = field(default_factory=dict, repr=False)

    @property
    def N(self) -> int:
        """Period length (number of steps)."""
        return len(self.X_grid)

    @property
    def k_grid(self) -> np.ndarray:
        """Step indices ``0 .. N-1`` of the grids (the discrete counterpart of ``t_grid``)."""
        return np.arange(self.N)

    @property
    def X(self) -> PeriodicSequence:
        """``X(k)``: the solution at step ``k`` (see :attr:`X_grid`)."""
        return PeriodicSequence(self.X_grid, "X")

    @property
    def K(self) -> PeriodicSequence:
        """``K(k)``: the gain at step ``k`` (see :attr:`K_grid`)."""
        return PeriodicSequence(self.K_grid, "K")

    @property
    def L(self) -> PeriodicSequence:
        """Alias of :attr:`K` (predictor gains ``L(k)``), the natural name for ``kind="filter"``."""
        return PeriodicSequence(self.K_grid, "L")

    @property
    def L_grid(self) -> np.ndarray | tuple:
        """Alias of :attr:`K_grid`."""
        return self.K_grid

    @property
    def M(self) -> PeriodicSequence | None:
        """``M(k)``: the measurement-update gain at step ``k`` (filter only, else ``None``)."""
        return None if self.M_grid is None else PeriodicSequence(self.M_grid, "M")


def _as_sequence(value: Any, name: str) -> list[np.ndarray] | np.ndarray:
    """A list of 2-D arrays (a periodic sequence) or a single 2-D array (constant)."""
    if isinstance(value, np.ndarray):
        if value.ndim == 3:
            return [as_matrix(v, f"{name}[{k}]", "") for k, v in enumerate(value)]
        return as_matrix(value, name, "")
    if isinstance(value, (list, tuple)):
        if len(value) == 0:
            raise ConfigError(f"{name} is an empty sequence")
        return [as_matrix(v, f"{name}[{k}]", "") for k, v in enumerate(value)]
    return as_matrix(value, name, "")


def _broadcast_sequences(seqs: dict[str, Any]) -> tuple[int, dict[str, list[np.ndarray]]]:
    lengths = {nm: len(v) for nm, v in seqs.items() if isinstance(v, list)}
    if lengths and len(set(lengths.values())) > 1:
        raise ConfigError(
            "the periodic sequences have different lengths: "
            + ", ".join(f"len({nm}) = {ln}" for nm, ln in lengths.items())
        )
    N = next(iter(lengths.values())) if lengths else 1
    out = {nm: (v if isinstance(v, list) else [v] * N) for nm, v in seqs.items()}
    return N, out


def _validate_dare(A, B, Q, R, names, kind):
    """Check the dimensions of a (possibly dimension-varying) periodic system."""
    nA, nB, nQ, nR = names
    N = len(A)
    ns = [a.shape[1] for a in A]  # n_k
    for k in range(N):
        k1 = (k + 1) % N
        if A[k].shape[0] != ns[k1]:
            raise ConfigError(
                f"{nA}[{k}] has shape {A[k].shape} but {nA}[{k1}] has {ns[k1]} columns: "
                f"{nA}[k] maps the state at step k (dimension n_k) to step k+1, so it must be "
                f"({ns[k1]}, {ns[k]})"
            )
    for k in range(N):
        k1 = (k + 1) % N
        r = R[k]
        if r.shape[0] != r.shape[1]:
            raise ConfigError(f"{nR}[{k}] has shape {r.shape}, expected a square matrix")
        m = r.shape[0]
        if kind == "control":
            exp_b = (ns[k1], m)
            parts = ([nA] if B[k].shape[0] != ns[k1] else []) + (
                [nR] if B[k].shape[1] != m else [])
            exp_q = (ns[k], ns[k])
        else:
            exp_b = (m, ns[k])
            parts = ([nR] if B[k].shape[0] != m else []) + (
                [nA] if B[k].shape[1] != ns[k] else [])
            exp_q = (ns[k1], ns[k1])
        if B[k].shape != exp_b:
            raise ConfigError(
                f"{nB}[{k}] has shape {B[k].shape}, expected {exp_b} to match "
                f"{match_text(parts or [nR])}"
            )
        if Q[k].shape != exp_q:
            raise ConfigError(f"{nQ}[{k}] has shape {Q[k].shape}, expected {exp_q} to match {nA}")


def _checksym(mats: list[np.ndarray], name: str, rtol: float, psd: bool) -> list[np.ndarray]:
    out = []
    for k, mat in enumerate(mats):
        scale = max(float(np.max(np.abs(mat))) if mat.size else 0.0, np.finfo(float).tiny)
        if mat.size and np.max(np.abs(mat - mat.T)) > rtol * scale:
            raise ConfigError(f"{name}[{k}] is not symmetric")
        ms = sym(mat)
        if psd and ms.size and np.min(np.linalg.eigvalsh(ms)) < -1e3 * EPS * scale * len(ms):
            raise ConfigError(f"{name}[{k}] is not positive semidefinite")
        out.append(ms)
    return out


def _dare_pencil(a, b, q, r):
    """Compressed extended symplectic pencil ``E z_{k+1} = F z_k`` for one step."""
    n1, n0 = a.shape
    m = r.shape[0]
    rows = n1 + n0 + m
    Ef = np.zeros((rows, 2 * n1))
    Ff = np.zeros((rows, 2 * n0))
    Uc = np.zeros((rows, m))
    Ef[:n1, :n1] = np.eye(n1)
    Ff[:n1, :n0] = a
    Uc[:n1] = -b
    Ef[n1:n1 + n0, n1:] = a.T
    Ff[n1:n1 + n0, :n0] = -q
    Ff[n1:n1 + n0, n0:] = np.eye(n0)
    Ef[n1 + n0:, n1:] = b.T
    Uc[n1 + n0:] = r
    if m:
        # row-balance the input equations before compressing them away
        Qf, Rf = np.linalg.qr(Uc, mode="complete")
        dr = np.abs(np.diag(Rf[:m]))
        if dr.size and dr.min() <= 1e3 * EPS * max(dr.max(), np.finfo(float).tiny):
            raise SolverError(
                "the input matrix [-B; R] is rank deficient at some step (R singular on a "
                "direction that B does not reach): the Riccati equation is ill-posed",
                status=SolverStatus.ILL_POSED
            )
        Nn = Qf[:, m:]
        return Nn.T @ Ef, Nn.T @ Ff
    return Ef, Ff


def _dare_balance(A: list, B: list, Q: list, R: list) -> np.ndarray | None:
    """Constant diagonal state scaling ``d`` (powers of 2; ``x = diag(d) x_s``) from balancing
    the period average of ``|[[A_k, G_k], [Q_k, A_k']]|`` with ``G_k = B_k (R_k + delta I)^-1 B_k'``
    (``delta`` tiny, so that a singular ``R`` is harmless), made symplectic as in
    :func:`scipy.linalg.solve_discrete_are`. ``None`` if no scaling is needed."""
    n = A[0].shape[0]
    M = np.zeros((2 * n, 2 * n))
    for a, b, q, r in zip(A, B, Q, R, strict=True):
        if b.shape[1]:
            dl = 1e-8 * (np.linalg.norm(r) + np.linalg.norm(b) ** 2) + np.finfo(float).tiny
            G = b @ np.linalg.solve(r + dl * np.eye(r.shape[0]), b.T)
        else:
            G = np.zeros((n, n))
        M[:n, :n] += np.abs(a)
        M[:n, n:] += np.abs(G)
        M[n:, :n] += np.abs(q)
        M[n:, n:] += np.abs(a.T)
    d = balancing_scales(M, symplectic=True)
    return None if np.all(d == 1.0) else d


def _dare_step(a, b, q, r, Xn):
    """One backward Riccati step ``X_k = Ric_k(X_{k+1})`` and the gain ``K_k``."""
    bx = b.T @ Xn
    G = r + bx @ b
    K = np.linalg.solve(G, bx @ a)
    Xk = q + a.T @ Xn @ a - (a.T @ bx.T) @ K
    return sym(Xk), K, G


def periodic_dare(
    A: Any,
    B: Any,
    Q: Any,
    R: Any,
    *,
    kind: str = "control",
    method: str = "auto",
    **options: Any,
) -> PeriodicDareSolution:
    """Periodic stabilising solution of the discrete-time periodic Riccati equation.

    Control form (``kind="control"``), ``k = 0 .. N-1`` and ``X_N = X_0``::

        X_k = Q_k + A_k' X_{k+1} A_k
              - A_k' X_{k+1} B_k (R_k + B_k' X_{k+1} B_k)^-1 B_k' X_{k+1} A_k

    for ``x_{k+1} = A_k x_k + B_k u_k``, cost ``sum x_k' Q_k x_k + u_k' R_k u_k``, optimal
    ``u_k = -K_k x_k``.

    Filter form (``kind="filter"``; pass ``A, C, W, V``): the one-step *predictor* Kalman
    filter of ``x_{k+1} = A_k x_k + w_k``, ``y_k = C_k x_k + v_k``, ``Cov(w_k) = W_k``,
    ``Cov(v_k) = V_k``. ``P_k = Cov(x_k | y_0 .. y_{k-1})`` (a priori covariance at step k)
    satisfies, with ``P_N = P_0``::

        P_{k+1} = A_k P_k A_k' + W_k
                  - A_k P_k C_k' (V_k + C_k P_k C_k')^-1 C_k P_k A_k'

    and the predictor ``xhat_{k+1|k} = A_k xhat_{k|k-1} + L_k (y_k - C_k xhat_{k|k-1})`` has
    ``L_k = A_k P_k C_k' (V_k + C_k P_k C_k')^-1``; the filtered estimate uses
    ``M_k = P_k C_k' (V_k + C_k P_k C_k')^-1``. It is solved by duality as the control problem
    ``Ad_j = A_{N-1-j}'``, ``Bd_j = C_{N-1-j}'``, ``Qd_j = W_{N-1-j}``, ``Rd_j = V_{N-1-j}``,
    whose solution is ``Xd_j = P_{(N-j) mod N}`` with gains ``Kd_j = L_{N-1-j}'``.

    Parameters
    ----------
    A, B, Q, R : sequence of array_like, or array_like
        Sequences of length ``N`` (lists/tuples of matrices or 3-D arrays indexed by ``k``);
        a single 2-D array is taken as constant over the period. State dimensions may vary with
        ``k``: ``A_k`` is ``(n_{k+1}, n_k)``, ``B_k`` ``(n_{k+1}, m_k)``, ``Q_k`` ``(n_k, n_k)``,
        ``R_k`` ``(m_k, m_k)``; for the filter ``C_k`` ``(p_k, n_k)``, ``W_k``
        ``(n_{k+1}, n_{k+1})``, ``V_k`` ``(p_k, p_k)``. ``Q`` (``W``) symmetric, ``R`` (``V``)
        symmetric positive semidefinite with ``R_k + B_k' X_{k+1} B_k`` positive definite
        (``R`` is never inverted). ``X`` is in units of the cost.
    kind : {"control", "filter"}
    method : {"auto", "collapse", "collapse-propagate"}
        ``"collapse"``: every ``X_k`` from the stable deflating subspace of its own collapsed
        cyclic pencil product. ``"collapse-propagate"``: ``X_0`` so, the others by the backward
        Riccati recursion (stable direction). ``"auto"``: ``"collapse"`` if ``N <= 256``.
    **options
        ``boundary_tol`` (1e-10: pencil eigenvalues with ``|ln|mu|| <= boundary_tol`` count as
        on the unit circle), ``cond_max`` (1e14, largest admissible ``cond(U1)``),
        ``symmetry_rtol`` (1e-8), ``auto_collapse_max`` (256), ``balance`` (True: constant
        symplectic diagonal state scaling when all ``n_k`` are equal).

    Returns
    -------
    PeriodicDareSolution

    Raises
    ------
    ConfigError
        Inconsistent shapes or lengths, non-symmetric ``Q``/``R``, indefinite ``R``.
    SolverError
        No stabilising solution (symplectic monodromy eigenvalues on the unit circle, or the
        stable subspace not projecting onto the state: not stabilisable), or
        ``R_k + B_k' X_{k+1} B_k`` singular.
    """
    if kind not in ("control", "filter"):
        raise ConfigError(f"kind must be 'control' or 'filter', got {kind!r}")
    if method not in METHODS:
        raise ConfigError(f"method must be one of {METHODS}, got {method!r}")
    opts = check_options(options, _DARE_DEFAULTS, "periodic_dare")
    names = ("A", "B", "Q", "R") if kind == "control" else ("A", "C", "W", "V")
    seqs = {nm: _as_sequence(v, nm) for nm, v in zip(names, (A, B, Q, R), strict=True)}
    N, s = _broadcast_sequences(seqs)
    uA, uB, uQ, uR = (s[nm] for nm in names)
    _validate_dare(uA, uB, uQ, uR, names, kind)
    uQ = _checksym(uQ, names[2], opts["symmetry_rtol"], psd=False)
    uR = _checksym(uR, names[3], opts["symmetry_rtol"], psd=True)

    if kind == "filter":
        dA = [uA[N - 1 - j].T for j in range(N)]
        dB = [uB[N - 1 - j].T for j in range(N)]
        dQ = [uQ[N - 1 - j] for j in range(N)]
        dR = [uR[N - 1 - j] for j in range(N)]
    else:
        dA, dB, dQ, dR = uA, uB, uQ, uR

    ns = [a.shape[1] for a in dA]
    used = method
    if method == "auto":
        used = "collapse" if N <= opts["auto_collapse_max"] else "collapse-propagate"

    equal = len(set(ns)) == 1
    dsc = _dare_balance(dA, dB, dQ, dR) if (opts["balance"] and equal) else None
    if dsc is not None:
        sA = [a * (dsc[None, :] / dsc[:, None]) for a in dA]
        sB = [b / dsc[:, None] for b in dB]
        sQ = [q * (dsc[:, None] * dsc[None, :]) for q in dQ]
    else:
        sA, sB, sQ = dA, dB, dQ
    Epen, Fpen = zip(*(_dare_pencil(sA[k], sB[k], sQ[k], dR[k]) for k in range(N)), strict=True)
    bt, cmax = opts["boundary_tol"], opts["cond_max"]
    Xs: list[np.ndarray] = [np.empty(0)] * N
    conds, asyms = [], []
    lam0 = None
    if used == "collapse":
        if equal and N > 1:
            Ec, Fc = collapse_all_starts(np.stack(Epen), np.stack(Fpen))
        else:
            pairs = [collapse_pencils(Epen, Fpen, st) if N > 1 else (Epen[0], Fpen[0])
                     for st in range(N)]
            Ec = [p[0] for p in pairs]
            Fc = [p[1] for p in pairs]
        for st in range(N):
            Xs[st], c, a, lam = node_solution(Fc[st], Ec[st], ns[st], f"k = {st}", bt, cmax)
            conds.append(c)
            asyms.append(a)
            if st == 0:
                lam0 = lam
    else:
        Ec0, Fc0 = collapse_pencils(Epen, Fpen, 0) if N > 1 else (Epen[0], Fpen[0])
        Xs[0], c, a, lam0 = node_solution(Fc0, Ec0, ns[0], "k = 0", bt, cmax)
        conds.append(c)
        asyms.append(a)
        Xcur = Xs[0]
        for k in range(N - 1, 0, -1):
            Xcur, _, _ = _dare_step(sA[k], sB[k], sQ[k], dR[k], Xcur)
            Xs[k] = Xcur
    if dsc is not None:  # back to the original coordinates, X = D^-1 X_s D^-1
        Xs = [x / (dsc[:, None] * dsc[None, :]) for x in Xs]

    # gains of the control-form problem
    dK = []
    defect = 0.0
    for k in range(N):
        Xn = Xs[(k + 1) % N]
        Xk, Kk, G = _dare_step(dA[k], dB[k], dQ[k], dR[k], Xn)
        if G.size:
            ev = np.linalg.eigvalsh(sym(G))
            if ev.min() <= 1e2 * EPS * max(ev.max(), np.finfo(float).tiny):
                raise SolverError(
                    f"R_k + B_k' X_(k+1) B_k is not positive definite at k = {k} (min "
                    f"eigenvalue {ev.min():.2e}): the optimal gain is not defined",
                    status=SolverStatus.ILL_POSED
                )
        defect = max(defect, float(np.linalg.norm(Xk - Xs[k])
                                   / max(np.linalg.norm(Xs[k]), 1e-300)))
        dK.append(Kk)

    if kind == "filter":
        P = [Xs[(N - k) % N] for k in range(N)]
        L = [dK[N - 1 - k].T for k in range(N)]
        Mg = []
        res = 0.0
        for k in range(N):
            a, c, w, v = uA[k], uB[k], uQ[k], uR[k]
            Pk = P[k]
            Sk = v + c @ Pk @ c.T
            Mg.append(np.linalg.solve(Sk, c @ Pk).T)
            lin = a @ Pk @ a.T
            quad = a @ Pk @ c.T @ np.linalg.solve(Sk, c @ Pk @ a.T)
            Pn = P[(k + 1) % N]
            r = Pn - (lin + w - quad)
            den = np.linalg.norm(Pn) + np.linalg.norm(w) + np.linalg.norm(lin)
            res = max(res, float(np.linalg.norm(r) / den) if den > 0 else 0.0)
        Acl = [uA[k] - L[k] @ uB[k] for k in range(N)]
        Xout, Kout, Mout = P, L, Mg
    else:
        res = 0.0
        for k in range(N):
            a, b, q, r = dA[k], dB[k], dQ[k], dR[k]
            Xn = Xs[(k + 1) % N]
            Xk, _, _ = _dare_step(a, b, q, r, Xn)
            den = np.linalg.norm(Xs[k]) + np.linalg.norm(q) + np.linalg.norm(a.T @ Xn @ a)
            rk = float(np.linalg.norm(Xs[k] - Xk) / den) if den > 0 else 0.0
            res = max(res, rk)
        Acl = [dA[k] - dB[k] @ dK[k] for k in range(N)]
        Xout, Kout, Mout = Xs, dK, None

    # closed-loop multipliers: collapse the pencils (I, Acl_k)
    if N == 1:
        mult = pencil_eigvals(Acl[0], np.eye(Acl[0].shape[0]))
    else:
        Ecl, Fcl = collapse_pencils([np.eye(a.shape[0]) for a in Acl], Acl, 0)
        mult = pencil_eigvals(Fcl, Ecl)

    hm = np.asarray(lam0)
    info = {
        "hamiltonian_eigenvalues": hm[np.argsort(-np.abs(hm))],
        "max_cond_U1": float(max(conds)),
        "max_asymmetry": float(max(asyms)),
        "node_defect": defect,
    }
    return PeriodicDareSolution(
        kind=kind,
        X_grid=_grid(Xout),
        K_grid=_grid(Kout),
        closed_loop_multipliers=mult,
        residual=float(res),
        M_grid=None if Mout is None else _grid(Mout),
        method=used,
        info=info,
    )
