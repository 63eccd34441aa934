"""Periodic Riccati equations: continuous-time (periodic CARE) and discrete-time (periodic DARE).

The rotating saddle trap makes the particle dynamics, seen by lab-frame detectors, periodic in
time with the rotation period ``T``. Optimal state feedback (LQR) and optimal estimation
(Kalman–Bucy / Kalman) then need the *periodic stabilising solution* of a Riccati equation.

Continuous time, control form (``kind="control"``)::

    -dX/dt = A(t)' X + X A(t) - X B(t) R(t)^-1 B(t)' X + Q(t),   X(t + T) = X(t),

with ``A - B K`` exponentially stable, ``K = R^-1 B' X``.

Continuous time, filter form (``kind="filter"``), the Kalman–Bucy covariance::

    dP/dt = A(t) P + P A(t)' - P C(t)' V(t)^-1 C(t) P + W(t),    P(t + T) = P(t),

with ``A - L C`` exponentially stable, ``L = P C' V^-1``.

Method (continuous time)
------------------------
Multiple shooting on the Hamiltonian system ``dz/dt = H(t) z``,
``H = [[A, -S], [-Q, -A']]``, ``S = B R^-1 B'``, after a constant symplectic diagonal balancing
``diag(D^-1, D) H diag(D, D^-1)`` (powers of 2; the periodic analogue of the balancing in
:func:`scipy.linalg.solve_continuous_are`). The period is cut into ``N`` uniform intervals
``[t_k, t_{k+1}]``; each interval's transition is represented as a *pencil*
``E_k z_{k+1} = F_k z_k`` with ``F_k = Phi(m_k, t_k)`` and ``E_k = Phi(m_k, t_{k+1})`` (``m_k`` the
interval midpoint: integrated forwards and backwards to the midpoint, so no factor carries more
than half an interval of growth). The factors come from a sixth-order Magnus integrator on
Gauss–Legendre nodes (Blanes, Casas & Ros, BIT 40 (2000) 434–450; exactly symplectic up to
round-off) whose step count is refined until a Richardson estimate of the relative error is below
``rtol``. Unless ``n_intervals`` is given, ``N`` starts from the logarithmic-norm bound and is
refined until no half-interval factor has ``ln ||Phi||_2 > growth_target``.

The cyclic product of the ``N`` pencils (the Hamiltonian monodromy at node ``k``) is *never
formed*: it is collapsed into one ``2n x 2n`` pencil by orthogonal transformations (P. Benner and
R. Byers, "Evaluating products of matrix pencils and collapsing matrix products", Numer. Linear
Algebra Appl. 8 (2001) 357–380), with the rows of the accumulated pencil ``[E, F]``
re-orthonormalised after every step (a left multiplication, so the relation is unchanged). The
re-orthonormalisation matters in practice: without it the collapsed pencil lost the slow modes
completely (relative error O(1) in ``X``) as soon as the monodromy spanned more than ``1/eps``
(fast and slow modes within one period, e.g. the cheap-control double integrator of the tests);
with orthonormal rows the pencil stays a well-scaled basis of the graph ``{(z_0, z_N)}`` of the
monodromy and those cases are solved to ~1e-14. The stable deflating
subspace ``span [U1; U2]`` of the collapsed pencil is computed with the reordered QZ
decomposition (:func:`scipy.linalg.ordqz`) and ``X(t_k) = U2 U1^-1``; if ``U1`` is
ill-conditioned (badly scaled ``X``) the QZ step is repeated once on the pencil rescaled by
``diag(D_k, D_k^-1)`` with ``D_k`` from ``diag X(t_k)``. With ``method="collapse"`` this is done
at every node (each from its own cyclic product, ``O(N^2 n^3)``); with
``method="collapse-propagate"`` only at ``t_0``, the other nodes following by the exact
linear-fractional (Möbius) map of each interval's transition run backwards in time, the
numerically stable direction of the control Riccati equation (``O(N n^3)``).

Between nodes ``X(t)`` is the exact Möbius propagation from the right-hand node ``t_{k+1}``
(backwards, the stable direction)::

    [U1; U2] = Phi(t, t_{k+1}) [I; X(t_{k+1})],    X(t) = U2 U1^-1,

with ``Phi`` integrated by the same Magnus scheme with the step size accepted for that interval.

The filter form is solved by duality (see :func:`periodic_care`).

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

Accuracy and limitations
------------------------
``X`` is typically accurate to ``1e-12``–``1e-15`` relative (see ``tests/test_riccati.py``); it
degrades like ``eps / sep`` when closed-loop multipliers approach the unit circle (CAREX 2.5:
``2e-9`` at ``eps = 1e-6``). The closed-loop multipliers are eigenvalues of one collapsed pencil:
those below about ``1e-15`` times the largest are only correct in absolute terms (their
exponents are then meaningless); :meth:`PeriodicCareSolution.closed_loop_floquet` gives an
independent Floquet analysis. Coefficients must be smooth inside each shooting interval
(discontinuities only at nodes ``k T / N``), otherwise the Magnus step control degrades.

Units: ``t`` and ``period_s`` in seconds; ``A`` in 1/s; ``X`` in units of the cost (the cost
rate ``x'Qx + u'Ru`` integrated over time, divided by the squared state units); ``K`` in
input units per state unit.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla

from saddlectl.errors import ConfigError, SolverError
from saddlectl.linalg.expm import expm_batch

__all__ = [
    "PeriodicCareSolution",
    "PeriodicDareSolution",
    "periodic_care",
    "periodic_dare",
]

_EPS = float(np.finfo(float).eps)
_SQ15 = math.sqrt(15.0)
_GL3 = np.array([0.5 - _SQ15 / 10.0, 0.5, 0.5 + _SQ15 / 10.0])

_CARE_DEFAULTS: dict[str, Any] = {
    "rtol": 1e-12,
    "growth_target": 2.0,
    "min_intervals": 8,
    "max_intervals": 2048,
    "max_substeps": 1 << 14,
    "boundary_tol": 1e-8,
    "cond_max": 1e14,
    "check_periodic": True,
    "periodic_rtol": 1e-8,
    "symmetry_rtol": 1e-8,
    "residual_samples": 32,
    "auto_collapse_max": 128,
    "balance": True,
}

_DARE_DEFAULTS: dict[str, Any] = {
    "boundary_tol": 1e-10,
    "cond_max": 1e14,
    "symmetry_rtol": 1e-8,
    "auto_collapse_max": 256,
    "balance": True,
}

_METHODS = ("auto", "collapse", "collapse-propagate")
_FD6 = ((1, 45.0), (2, -9.0), (3, 1.0))  # f'(0) ~ sum_j w_j (f(j) - f(-j)) / 60


# ------------------------------------------------------------------------------------------------
# results
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PeriodicCareSolution:
    """Periodic stabilising solution of a continuous-time Riccati differential equation.

    Attributes
    ----------
    kind : {"control", "filter"}
        Which equation was solved (see :func:`periodic_care`).
    period_s : float
        Period ``T`` in s.
    t_grid : ndarray, shape (N,)
        Shooting nodes ``t_k = k T / N`` in s, ``k = 0..N-1``.
    X_grid : ndarray, shape (N, n, n)
        ``X(t_k)`` (control; units of the cost) or ``P(t_k)`` (filter; covariance units, i.e.
        squared state units).
    K_grid : ndarray, shape (N, m, n) or (N, n, p)
        Control gain ``K(t_k) = R^-1 B' X`` (shape ``(m, n)``) or filter gain
        ``L(t_k) = P C' V^-1`` (shape ``(n, p)``).
    closed_loop_multipliers : ndarray of complex, shape (n,)
        Floquet multipliers of ``A - B K`` (control) or ``A - L C`` (filter), sorted by
        decreasing modulus; all inside the unit circle for a stabilising solution.
    residual : float
        Maximum over sample points of the relative residual of the Riccati differential
        equation, with ``dX/dt`` estimated from ``X(t)`` by sixth-order central differences
        (steps ``d`` and ``2d``, ``h/128 <= d <= h/16``, Richardson-extrapolated to eighth
        order; ``h = T/N``)::

            ||dX/dt + A'X + XA - XSX + Q||_F / (||dX/dt|| + ||A'X + XA|| + ||XSX|| + ||Q||)

        (for the filter, the same quantity for the filter equation).
    node_defect : float
        Maximum relative mismatch ``||X_k - M_k(X_{k+1})||_F / ||X_k||_F`` between the node
        values and the Möbius propagation of the next node over one interval (with
        ``method="collapse-propagate"``: the mismatch after one full period).
    n_intervals : int
        Number of shooting intervals ``N``.
    method : str
        Method actually used (``"collapse"`` or ``"collapse-propagate"``).
    info : dict
        Diagnostics: ``hamiltonian_multipliers`` (all ``2n`` eigenvalues of the Hamiltonian
        monodromy at ``t_0``), ``max_half_interval_growth`` (largest ``ln ||Phi||_2`` of a
        half-interval factor), ``growth_target_met``, ``max_cond_U1``, ``max_asymmetry`` (of
        ``U2 U1^-1`` before symmetrisation), ``substeps`` (Magnus steps per half interval),
        ``grid_refinements``, ``residual_samples``.
    """

    kind: str
    period_s: float
    t_grid: np.ndarray
    X_grid: np.ndarray
    K_grid: np.ndarray
    closed_loop_multipliers: np.ndarray
    residual: float
    node_defect: float
    n_intervals: int
    method: str
    info: dict = field(default_factory=dict, repr=False)
    _interp: Any = field(default=None, repr=False, compare=False)

    @property
    def closed_loop_exponents(self) -> np.ndarray:
        """Floquet exponents ``ln(mu) / T`` in 1/s (principal branch) of the closed loop."""
        mu = np.asarray(self.closed_loop_multipliers, dtype=complex)
        with np.errstate(divide="ignore"):
            return np.log(mu) / self.period_s

    def _map_time(self, t: np.ndarray) -> np.ndarray:
        T = self.period_s
        if self.kind == "filter":
            return np.mod(-t, T)
        return np.mod(t, T)

    def X(self, t: float | Sequence[float] | np.ndarray) -> np.ndarray:
        """Evaluate the periodic solution at time(s) ``t``.

        Parameters
        ----------
        t : float or array_like
            Time(s) in s, any real value (the solution is ``T``-periodic).

        Returns
        -------
        ndarray
            ``(n, n)`` for a scalar ``t``, ``(len(t), n, n)`` otherwise. Units of the cost
            (control) or covariance units (filter).
        """
        ts = np.asarray(t, dtype=float)
        out = self._interp.X_many(self._map_time(np.atleast_1d(ts).ravel()))
        return out[0] if ts.ndim == 0 else out.reshape((*ts.shape, *out.shape[1:]))

    def K(self, t: float | Sequence[float] | np.ndarray) -> np.ndarray:
        """Evaluate the gain at time(s) ``t`` (s).

        Control: ``K(t) = R^-1 B' X`` with shape ``(m, n)``, used as ``u = -K x``.
        Filter: ``L(t) = P C' V^-1`` with shape ``(n, p)``, used as
        ``dxhat/dt = A xhat + B u + L (y - C xhat)``.
        """
        ts = np.asarray(t, dtype=float)
        out = self._interp.K_many(self._map_time(np.atleast_1d(ts).ravel()))
        if self.kind == "filter":
            out = np.swapaxes(out, 1, 2)
        return out[0] if ts.ndim == 0 else out.reshape((*ts.shape, *out.shape[1:]))

    def L(self, t: float | Sequence[float] | np.ndarray) -> np.ndarray:
        """Alias of :meth:`K`, the natural name of the gain for ``kind="filter"``."""
        return self.K(t)

    def closed_loop_floquet(self, **kwargs: Any) -> Any:
        """Independent Floquet analysis of the closed loop with :mod:`saddlectl.stability.floquet`.

        Calls ``saddlectl.stability.floquet.floquet(A_cl, period_s, vectorized=True, **kwargs)``
        with ``A_cl(t) = A - B K`` (control) or ``A - L C`` (filter), evaluated from the
        Möbius interpolant (:meth:`closed_loop_matrix`), and returns its ``FloquetResult``. This
        integrates the closed loop independently of the transition matrices behind
        :attr:`closed_loop_multipliers`. Imported lazily; raises :class:`ImportError` if that
        module is not available.
        """
        from saddlectl.stability.floquet import floquet

        kwargs.setdefault("vectorized", True)
        return floquet(self.closed_loop_matrix, self.period_s, **kwargs)

    def closed_loop_matrix(self, t: float | Sequence[float] | np.ndarray) -> np.ndarray:
        """``A - B K(t)`` (control) or ``A - L(t) C`` (filter) in 1/s, for scalar or array ``t``."""
        ts = np.asarray(t, dtype=float)
        ss = self._map_time(np.atleast_1d(ts).ravel())
        a, b, _, _ = self._interp.problem._coeff_batch(ss, scaled=False)
        acl = a - b @ self._interp.K_many(ss)
        # control form: A - B K; filter form: the dual closed loop is (A - L C)(t)'.
        if self.kind == "filter":
            acl = np.swapaxes(acl, 1, 2)
        return acl[0] if ts.ndim == 0 else acl.reshape((*ts.shape, *acl.shape[1:]))


@dataclass(frozen=True)
class PeriodicDareSolution:
    """Periodic stabilising solution of a discrete-time periodic Riccati equation.

    Attributes
    ----------
    kind : {"control", "filter"}
        Which recursion was solved (see :func:`periodic_dare`).
    X : list of ndarray
        Control: ``X_0 .. X_{N-1}`` (units of the cost). Filter: the *predicted* (a priori)
        covariances ``P_0 .. P_{N-1}``, ``P_k = Cov(x_k | y_0 .. y_{k-1})``.
    K : list of ndarray
        Control: ``K_k = (R_k + B_k' X_{k+1} B_k)^-1 B_k' X_{k+1} A_k`` (``u_k = -K_k x_k``).
        Filter: predictor gains ``L_k = A_k P_k C_k' (V_k + C_k P_k C_k')^-1``.
    closed_loop_multipliers : ndarray of complex
        Eigenvalues of ``(A_{N-1} - B_{N-1} K_{N-1}) ... (A_0 - B_0 K_0)`` (control) or of
        ``(A_{N-1} - L_{N-1} C_{N-1}) ... (A_0 - L_0 C_0)`` (filter), computed from the collapsed
        product (never formed explicitly), sorted by decreasing modulus.
    residual : float
        ``max_k ||X_k - Ric_k(X_{k+1})||_F / (||X_k|| + ||Q_k|| + ||A_k' X_{k+1} A_k||)``
        (filter: the same for the forward covariance recursion).
    M : list of ndarray or None
        Filter only: measurement-update gains ``M_k = P_k C_k' (V_k + C_k P_k C_k')^-1``
        (``xhat_{k|k} = xhat_{k|k-1} + M_k (y_k - C_k xhat_{k|k-1})``, ``L_k = A_k M_k``).
    method : str
        ``"collapse"`` or ``"collapse-propagate"``.
    info : dict
        ``hamiltonian_eigenvalues`` (eigenvalues of the collapsed symplectic pencil at ``k=0``),
        ``max_cond_U1``, ``max_asymmetry``, ``node_defect``.
    """

    kind: str
    X: list
    K: list
    closed_loop_multipliers: np.ndarray
    residual: float
    M: list | None = None
    method: str = "collapse"
    info: dict = field(default_factory=dict, repr=False)

    @property
    def N(self) -> int:
        """Period length (number of steps)."""
        return len(self.X)

    @property
    def L(self) -> list:
        """Alias of :attr:`K` (predictor gains) for ``kind="filter"``."""
        return self.K


# ------------------------------------------------------------------------------------------------
# small helpers
# ------------------------------------------------------------------------------------------------


def _as_matrix(value: Any, name: str, where: str) -> np.ndarray:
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


def _match_text(parts: list[str]) -> str:
    return " and ".join(parts)


def _check_options(options: dict[str, Any], defaults: dict[str, Any], func: str) -> dict:
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        raise ConfigError(
            f"{func}: unknown option(s) {unknown}; allowed are {sorted(defaults)}"
        )
    return {**defaults, **options}


def _fnorm(a: np.ndarray, axis: tuple[int, int] = (-2, -1)) -> np.ndarray:
    return np.sqrt(np.sum(np.abs(a) ** 2, axis=axis))


def _sym(a: np.ndarray) -> np.ndarray:
    return 0.5 * (a + np.swapaxes(a, -1, -2))


def _orth_rows(accE: np.ndarray, accF: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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


def _collapse_batched(E: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Collapse the cyclic products of square pencils for every starting index at once.

    Pencil ``k`` is ``E[k] z_{k+1} = F[k] z_k``. Returns ``(Ec, Fc)`` with
    ``Ec[s]^-1 Fc[s] = Phi_{s-1} ... Phi_0 Phi_{N-1} ... Phi_s`` where
    ``Phi_k = E[k]^-1 F[k]`` (Benner & Byers 2001), without inverting anything. After every
    step the rows of ``[Ec, Fc]`` are re-orthonormalised (:func:`_orth_rows`).
    """
    N, d, _ = E.shape
    accE, accF = _orth_rows(E, F)
    for j in range(1, N):
        En = np.roll(E, -j, axis=0)
        Fn = np.roll(F, -j, axis=0)
        S = np.concatenate([accE, Fn], axis=1)  # (N, 2d, d)
        Qf, _ = np.linalg.qr(S, mode="complete")
        Nl = np.swapaxes(Qf[:, :, d:], 1, 2)  # (N, d, 2d), rows orthogonal to range(S)
        accE, accF = _orth_rows(-Nl[:, :, d:] @ En, Nl[:, :, :d] @ accF)
    return accE, accF


def _collapse_one(E: Sequence[np.ndarray], F: Sequence[np.ndarray], start: int = 0):
    """Collapse the cyclic product of (possibly rectangular) pencils starting at ``start``.

    Pencil ``k``: ``E[k] z_{k+1} = F[k] z_k`` with ``E[k]`` of shape ``(r_k, d_{k+1})`` and
    ``F[k]`` of shape ``(r_k, d_k)``, ``r_k >= d_{k+1}``. Returns a pencil ``(Ec, Fc)`` with
    ``Ec z_{start+N} = Fc z_start`` (square when ``sum_k (r_k - d_{k+1}) = d_start``).
    """
    N = len(E)
    accE, accF = _orth_rows(np.array(E[start], dtype=float), np.array(F[start], dtype=float))
    for j in range(1, N):
        i = (start + j) % N
        S = np.vstack([accE, F[i]])
        d = S.shape[1]
        if S.shape[0] <= d:
            raise SolverError("pencil product collapse: too few equations (singular pencil)")
        Qf, _ = np.linalg.qr(S, mode="complete")
        Nl = Qf[:, d:].T
        r = accE.shape[0]
        Y = Nl[:, :r]
        Xm = -Nl[:, r:]
        accE, accF = _orth_rows(Xm @ E[i], Y @ accF)
    return accE, accF


def _pencil_eigvals(Fc: np.ndarray, Ec: np.ndarray) -> np.ndarray:
    alpha, beta = sla.eigvals(Fc, Ec, homogeneous_eigvals=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = alpha / beta
    lam = np.where(np.abs(beta) == 0, np.inf, lam)
    return lam[np.argsort(-np.abs(lam))]


def _stable_subspace(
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
            f"QZ decomposition of the collapsed pencil at {where} failed: {exc}"
        ) from exc
    mod_a = np.abs(alpha)
    mod_b = np.abs(beta)
    if np.any((mod_a == 0) & (mod_b == 0)) or not np.all(np.isfinite(mod_a + mod_b)):
        raise SolverError(
            f"the collapsed monodromy pencil at {where} is singular (an eigenvalue 0/0): the "
            "Riccati equation is ill-posed"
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
            "detectable on the boundary)"
        )
    n_stable = int(np.sum(mod_a < mod_b))
    if n_stable != n:
        raise SolverError(
            f"no stabilising solution: the monodromy pencil at {where} has {n_stable} stable "
            f"eigenvalues, expected {n}"
        )
    return Z[:, :n], lam


def _x_from_subspace(U: np.ndarray, n: int) -> tuple[np.ndarray | None, float, float]:
    """``X = U2 U1^-1`` (symmetrised), ``cond(U1)`` and the relative asymmetry of ``U2 U1^-1``."""
    U1 = U[:n]
    U2 = U[n:]
    c = float(np.linalg.cond(U1)) if n else 1.0
    if not np.isfinite(c) or c > 1.0 / _EPS:
        return None, c, math.inf
    X = np.linalg.solve(U1.T, U2.T).T
    nx = np.linalg.norm(X)
    asym = float(np.linalg.norm(X - X.T) / nx) if nx > 0 else 0.0
    return _sym(X), c, asym


def _node_solution(Fc: np.ndarray, Ec: np.ndarray, n: int, where: str, boundary_tol: float,
                   cond_max: float) -> tuple[np.ndarray, float, float, np.ndarray]:
    """Stabilising ``X`` at one node from its collapsed monodromy pencil ``Fc - lambda Ec``.

    If ``U1`` is ill-conditioned (``X`` badly scaled) the QZ step is repeated on the pencil
    right-scaled by ``diag(D, D^-1)``, ``D = 2^round(-log2(diag|X|)/2)`` from the first pass
    (symplectic, exact in floating point), which makes the scaled ``X`` have a unit diagonal;
    the better-conditioned result is kept. Returns ``(X, cond(U1), asymmetry, eigenvalues)``.
    """
    U, lam = _stable_subspace(Fc, Ec, n, where, boundary_tol)
    X, c, asym = _x_from_subspace(U, n)
    if X is not None and c > 10.0:
        dg = np.abs(np.diag(X))
        big = dg > 1e-12 * max(float(dg.max()), np.finfo(float).tiny)
        d = np.where(big, 2.0 ** np.round(-0.5 * np.log2(np.where(big, dg, 1.0))), 1.0)
        if not np.all(d == 1.0):
            Tsc = np.concatenate([d, 1.0 / d])
            try:
                U2, _ = _stable_subspace(Fc * Tsc, Ec * Tsc, n, where, boundary_tol)
            except SolverError:
                U2 = None
            if U2 is not None:
                X2, c2, a2 = _x_from_subspace(U2, n)
                if X2 is not None and c2 < c:
                    X, c, asym = X2 / (d[:, None] * d[None, :]), c2, a2
    if X is None or c > cond_max:
        raise SolverError(
            f"no stabilising solution: (A, B) is not stabilisable — the stable invariant "
            f"subspace of the Hamiltonian/symplectic monodromy at {where} does not project onto "
            f"the state space (cond(U1) = {c:.2e} > cond_max = {cond_max:.1e}); an unstable "
            "mode is uncontrollable (or nearly so)"
        )
    return X, c, asym, lam


def _mobius(Phi: np.ndarray, X: np.ndarray, n: int) -> np.ndarray:
    """``[U1; U2] = Phi [I; X]``, return ``U2 U1^-1`` (symmetrised)."""
    U1 = Phi[..., :n, :n] + Phi[..., :n, n:] @ X
    U2 = Phi[..., n:, :n] + Phi[..., n:, n:] @ X
    return _sym(np.swapaxes(np.linalg.solve(np.swapaxes(U1, -1, -2), np.swapaxes(U2, -1, -2)),
                            -1, -2))


# ------------------------------------------------------------------------------------------------
# continuous time
# ------------------------------------------------------------------------------------------------


class _Coefficient:
    """A constant matrix or a callable ``t -> matrix`` with shape checking."""

    def __init__(self, value: Any, name: str):
        self.name = name
        if callable(value):
            self.fun: Callable[[float], Any] | None = value
            self.const = None
        else:
            self.fun = None
            self.const = _as_matrix(value, name, "")

    @property
    def is_const(self) -> bool:
        return self.fun is None

    def raw(self, t: float) -> np.ndarray:
        if self.fun is None:
            return self.const
        try:
            val = self.fun(t)
        except (ConfigError, SolverError):
            raise
        except Exception as exc:  # a user callable failed: report which one and where
            raise ConfigError(f"{self.name}(t) raised at t = {t:g} s: {exc!r}") from exc
        if type(val) is np.ndarray and val.ndim == 2 and val.dtype == np.float64:
            return val  # fast path; finiteness is checked batch-wise by the caller
        return _as_matrix(val, f"{self.name}(t)", f" at t = {t:g} s")


class _CareProblem:
    """Continuous periodic Riccati problem in control form (after the filter duality map).

    For ``kind="filter"`` with user data ``(A, C, W, V)`` the control-form coefficients at
    (dual) time ``s`` are ``A(tau)'``, ``C(tau)'``, ``W(tau)``, ``V(tau)`` with
    ``tau = (-s) mod T``.
    """

    def __init__(self, A, B, Q, R, period_s: float, kind: str, opts: dict):
        self.kind = kind
        self.T = period_s
        names = ("A", "B", "Q", "R") if kind == "control" else ("A", "C", "W", "V")
        self.names = names
        self.cA, self.cB, self.cQ, self.cR = (
            _Coefficient(v, nm) for v, nm in zip((A, B, Q, R), names, strict=True)
        )
        a0 = self.cA.raw(0.0)
        if a0.shape[0] != a0.shape[1]:
            raise ConfigError(f"A(t) has shape {a0.shape}, expected a square matrix (n, n)")
        r0 = self.cR.raw(0.0)
        rn = names[3]
        if r0.shape[0] != r0.shape[1]:
            raise ConfigError(f"{rn}(t) has shape {r0.shape}, expected a square matrix")
        self.n = a0.shape[0]
        self.m = r0.shape[0]
        self.symmetry_rtol = opts["symmetry_rtol"]
        self.is_const = all(c.is_const for c in (self.cA, self.cB, self.cQ, self.cR))
        self._H0: np.ndarray | None = None
        self.d = np.ones(self.n)  # state scaling x = diag(d) x_scaled (powers of 2)
        # full validation at t = 0 (shapes, symmetry, definiteness)
        self._ham_batch(np.array([0.0]))
        if opts["check_periodic"] and not self.is_const:
            self._check_periodic(opts["periodic_rtol"])
        if opts["balance"]:
            self._balance()
        if self.is_const:
            self._H0 = self._ham_one(0.0)

    def _balance(self, n_samples: int = 16) -> None:
        """Symplectic diagonal balancing ``diag(D^-1, D) H diag(D, D^-1)`` with a constant
        ``D`` (powers of 2, so exact), from the time-averaged ``|H(t)|`` (the periodic version of
        the balancing in :func:`scipy.linalg.solve_continuous_are`, after Benner)."""
        n = self.n
        ss = np.array([0.0]) if self.is_const else self.T * np.arange(n_samples) / n_samples
        M = np.mean(np.abs(self._ham_batch(ss)), axis=0)
        np.fill_diagonal(M, 0.0)
        if not np.any(M):
            return
        _, (sca, _) = sla.matrix_balance(M, permute=False, separate=True)
        lg = np.log2(sca)
        self.d = 2.0 ** (-np.round((lg[n:] - lg[:n]) / 2.0))

    def unscale_X(self, Xs: np.ndarray) -> np.ndarray:
        """Balanced -> original coordinates, ``X = D^-1 X_s D^-1``."""
        return Xs / (self.d[:, None] * self.d[None, :])

    # -- user-form evaluation with validation ---------------------------------------------------
    def user(self, tau: float):
        n, m = self.n, self.m
        _, nB, nQ, nR = self.names
        a = self.cA.raw(tau)
        b = self.cB.raw(tau)
        q = self.cQ.raw(tau)
        r = self.cR.raw(tau)
        if a.shape != (n, n):
            raise ConfigError(
                f"A(t) has shape {a.shape}, expected {(n, n)} (at t = {tau:g} s; the state "
                f"dimension fixed by A(0) is {n})"
            )
        if r.shape != (m, m):
            raise ConfigError(
                f"{nR}(t) has shape {r.shape}, expected {(m, m)} (at t = {tau:g} s)"
            )
        expected_b = (n, m) if self.kind == "control" else (m, n)
        if b.shape != expected_b:
            parts = []
            if self.kind == "control":
                if b.shape[0] != n:
                    parts.append("A")
                if b.shape[1] != m:
                    parts.append(nR)
            else:
                if b.shape[0] != m:
                    parts.append(nR)
                if b.shape[1] != n:
                    parts.append("A")
            raise ConfigError(
                f"{nB}(t) has shape {b.shape}, expected {expected_b} to match "
                f"{_match_text(parts or [nR])} (at t = {tau:g} s)"
            )
        if q.shape != (n, n):
            raise ConfigError(
                f"{nQ}(t) has shape {q.shape}, expected {(n, n)} to match A (at t = {tau:g} s)"
            )
        return a, b, q, r

    def _check_symmetric(self, mats: np.ndarray, name: str, ss: np.ndarray) -> np.ndarray:
        """Batch symmetry check (relative to the largest entry); returns the symmetric part."""
        if mats.shape[-1] == 0:
            return mats
        scale = np.maximum(np.max(np.abs(mats), axis=(1, 2)), np.finfo(float).tiny)
        asym = np.max(np.abs(mats - np.swapaxes(mats, 1, 2)), axis=(1, 2))
        bad = np.flatnonzero(asym > self.symmetry_rtol * scale)
        if bad.size:
            raise ConfigError(
                f"{name}(t) is not symmetric at t = {self.tau(float(ss[bad[0]])):g} s "
                f"(max |{name} - {name}'| = {asym[bad[0]]:.2e})"
            )
        return _sym(mats)

    def _check_periodic(self, rtol: float) -> None:
        for coef in (self.cA, self.cB, self.cQ, self.cR):
            v0 = coef.raw(0.0)
            v1 = coef.raw(self.T)
            if v0.shape != v1.shape:
                raise ConfigError(
                    f"{coef.name}(t) has shape {v0.shape} at t = 0 but {v1.shape} at "
                    f"t = period_s = {self.T:g} s"
                )
            scale = max(float(np.linalg.norm(v0)), float(np.linalg.norm(v1)), 1e-300)
            d = float(np.linalg.norm(v1 - v0)) / scale
            if d > rtol:
                raise ConfigError(
                    f"{coef.name}(t) is not periodic with period_s = {self.T:g} s: "
                    f"||{coef.name}(T) - {coef.name}(0)|| / ||{coef.name}(0)|| = {d:.2e} "
                    f"(> periodic_rtol = {rtol:g})"
                )

    # -- control-form evaluation ----------------------------------------------------------------
    def tau(self, s: float) -> float:
        if self.kind == "control":
            return s
        return float(np.mod(-s, self.T))

    def coeffs(self, s: float):
        """Control-form ``(A, B, Q, R)`` at control-form time ``s``."""
        a, b, q, r = self.user(self.tau(s))
        if self.kind == "filter":
            return a.T, b.T, q, r
        return a, b, q, r

    def _coeff_batch(self, ss: np.ndarray, scaled: bool = True):
        n, m = self.n, self.m
        K = ss.size
        a = np.empty((K, n, n))
        b = np.empty((K, n, m))
        q = np.empty((K, n, n))
        r = np.empty((K, m, m))
        for i, s in enumerate(ss):
            a[i], b[i], q[i], r[i] = self.coeffs(float(s))
        for arr, nm in zip((a, b, q, r), self.names, strict=True):
            fin = np.isfinite(arr).all(axis=(1, 2))
            if not fin.all():
                bad = int(np.flatnonzero(~fin)[0])
                raise ConfigError(
                    f"{nm}(t) contains non-finite values at t = {self.tau(float(ss[bad])):g} s"
                )
        q = self._check_symmetric(q, self.names[2], ss)
        r = self._check_symmetric(r, self.names[3], ss)
        if scaled:
            d = self.d
            a = a * (d[None, None, :] / d[None, :, None])
            b = b / d[None, :, None]
            q = q * (d[None, :, None] * d[None, None, :])
        return a, b, q, r

    def _s_batch(self, b: np.ndarray, r: np.ndarray, ss: np.ndarray) -> np.ndarray:
        """``S = B R^-1 B'`` via a Cholesky factor of ``R`` (batched)."""
        if self.m == 0:
            return np.zeros((b.shape[0], self.n, self.n))
        try:
            Lc = np.linalg.cholesky(r)
        except np.linalg.LinAlgError:
            for i in range(r.shape[0]):
                try:
                    np.linalg.cholesky(r[i])
                except np.linalg.LinAlgError:
                    raise ConfigError(
                        f"{self.names[3]}(t) is not positive definite at "
                        f"t = {self.tau(float(ss[i])):g} s"
                    ) from None
            raise
        G = np.linalg.solve(Lc, np.swapaxes(b, 1, 2))
        return np.swapaxes(G, 1, 2) @ G

    def _ham_batch(self, ss: np.ndarray) -> np.ndarray:
        a, b, q, r = self._coeff_batch(ss)
        S = self._s_batch(b, r, ss)
        n = self.n
        H = np.empty((ss.size, 2 * n, 2 * n))
        H[:, :n, :n] = a
        H[:, :n, n:] = -S
        H[:, n:, :n] = -q
        H[:, n:, n:] = -np.swapaxes(a, 1, 2)
        return H

    def _ham_one(self, s: float) -> np.ndarray:
        return self._ham_batch(np.array([s]))[0]

    def ham(self, ss: np.ndarray) -> np.ndarray:
        ss = np.asarray(ss, dtype=float)
        d = 2 * self.n
        if self._H0 is not None:
            return np.broadcast_to(self._H0, (*ss.shape, d, d))
        return self._ham_batch(ss.ravel()).reshape((*ss.shape, d, d))

    def gain(self, s: float, X: np.ndarray) -> np.ndarray:
        """``K = R^-1 B' X`` in original coordinates (``X`` unscaled)."""
        if self.m == 0:
            return np.zeros((0, self.n))
        _, b, _, r = self._coeff_batch(np.array([s]), scaled=False)
        return np.linalg.solve(r[0], b[0].T @ X)

    def residual(self, s: float, X: np.ndarray, Xdot: np.ndarray) -> float:
        """Relative residual of the control-form equation in original coordinates."""
        ss = np.array([s])
        a, b, q, r = self._coeff_batch(ss, scaled=False)
        S = self._s_batch(b, r, ss)[0]
        a, q = a[0], q[0]
        lin = a.T @ X + X @ a
        quad = X @ S @ X
        res = Xdot + lin - quad + q
        den = (np.linalg.norm(Xdot) + np.linalg.norm(lin) + np.linalg.norm(quad)
               + np.linalg.norm(q))
        return float(np.linalg.norm(res) / den) if den > 0 else float(np.linalg.norm(res))


def _magnus_batch(problem: _CareProblem, ta: np.ndarray, tb: np.ndarray, M: int) -> np.ndarray:
    """Sixth-order Magnus transition ``Phi(tb, ta)`` with ``M`` equal steps, batched over segments."""
    K = ta.size
    d = 2 * problem.n
    h = (tb - ta) / M  # (K,)
    j = np.arange(M)
    ts = ta[:, None, None] + h[:, None, None] * (j[None, :, None] + _GL3[None, None, :])
    H = problem.ham(ts)  # (K, M, 3, d, d)
    hh = h[:, None, None, None]
    A1, A2, A3 = H[:, :, 0], H[:, :, 1], H[:, :, 2]
    a1 = hh * A2
    a2 = (_SQ15 / 3.0) * hh * (A3 - A1)
    a3 = (10.0 / 3.0) * hh * (A3 - 2.0 * A2 + A1)

    def comm(x, y):
        return x @ y - y @ x

    C1 = comm(a1, a2)
    C2 = -comm(a1, 2.0 * a3 + C1) / 60.0
    Om = a1 + a3 / 12.0 + comm(-20.0 * a1 - a3 + C1, a2 + C2) / 240.0
    Ex = expm_batch(Om.reshape(K * M, d, d)).reshape(K, M, d, d)
    Phi = Ex[:, 0]
    for i in range(1, M):
        Phi = Ex[:, i] @ Phi
    return Phi


def _magnus_fixed(problem: _CareProblem, ta: np.ndarray, tb: np.ndarray,
                  M: np.ndarray) -> np.ndarray:
    out = np.empty((ta.size, 2 * problem.n, 2 * problem.n))
    for mval in np.unique(M):
        idx = np.flatnonzero(M == mval)
        out[idx] = _magnus_batch(problem, ta[idx], tb[idx], int(mval))
    return out


def _transitions_adaptive(problem: _CareProblem, ta: np.ndarray, tb: np.ndarray,
                          rtol: float, max_substeps: int) -> tuple[np.ndarray, np.ndarray]:
    """Transition matrices ``Phi(tb, ta)``, refining the Magnus step count until the Richardson
    estimate ``||Phi_b - Phi_a|| / ((M_b / M_a)^6 - 1)`` of the relative error of the finer one is
    at most ``rtol``. The next step count is predicted from the sixth-order error law (at most
    four times the current one) instead of plain doubling."""
    K = ta.size
    Ma = np.ones(K, dtype=int)
    Pa = _magnus_fixed(problem, ta, tb, Ma)
    Mb = 2 * Ma
    Pb = _magnus_fixed(problem, ta, tb, Mb)
    done = np.zeros(K, dtype=bool)
    while True:
        with np.errstate(over="ignore", invalid="ignore"):
            err = (_fnorm(Pb - Pa) / np.maximum(_fnorm(Pb), 1e-300)
                   / ((Mb / Ma).astype(float) ** 6 - 1.0))
        ok = np.isfinite(err) & (err <= rtol) & np.all(np.isfinite(Pb), axis=(1, 2))
        done |= ok
        idx = np.flatnonzero(~done)
        if idx.size == 0:
            break
        e = err[idx]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            pred = Mb[idx] * (e / (0.3 * rtol)) ** (1.0 / 6.0)
        pred = np.where(np.isfinite(pred), pred, 4.0 * Mb[idx])
        Mn = np.clip(2 ** np.ceil(np.log2(np.maximum(pred, 1.0))), 2 * Mb[idx], 4 * Mb[idx])
        Mn = Mn.astype(int)
        if int(Mn.max()) > max_substeps:
            raise SolverError(
                f"Hamiltonian transition matrices did not converge to rtol = {rtol:g} with "
                f"{max_substeps} Magnus steps per half interval; increase n_intervals or "
                "max_substeps, or check the coefficients for discontinuities inside intervals"
            )
        Pn = _magnus_fixed(problem, ta[idx], tb[idx], Mn)
        Pa[idx], Ma[idx] = Pb[idx], Mb[idx]
        Pb[idx], Mb[idx] = Pn, Mn
    return Pb, Mb


class _CareInterpolant:
    """Node values (balanced coordinates) plus exact Möbius propagation (control-form time)."""

    def __init__(self, problem: _CareProblem, N: int, Xn: np.ndarray, hsub: np.ndarray):
        self.problem = problem
        self.N = N
        self.h = problem.T / N
        self.Xn = Xn
        self.hsub = hsub  # accepted Magnus step per interval

    def chain(self, k: int, targets: Sequence[float]) -> list[np.ndarray]:
        """``Phi(t_j, t_{k+1})`` for successive targets inside interval ``k`` (backward chain)."""
        n2 = 2 * self.problem.n
        start = (k + 1) * self.h
        cur = np.eye(n2)
        out = []
        for tgt in targets:
            L = abs(start - tgt)
            if L == 0.0:
                out.append(cur.copy())
                continue
            M = max(1, math.ceil(L / self.hsub[k] - 1e-9))
            step = _magnus_batch(self.problem, np.array([start]), np.array([tgt]), M)[0]
            cur = step @ cur
            out.append(cur.copy())
            start = tgt
        return out

    def X(self, s: float) -> np.ndarray:
        return self.X_many(np.array([s]))[0]

    def X_many(self, ss: np.ndarray) -> np.ndarray:
        """``X`` (original coordinates) at control-form times ``ss``; one backward chain per
        interval through all requested times in it (so many times cost about one interval)."""
        n, N, h = self.problem.n, self.N, self.h
        ss = np.mod(np.asarray(ss, dtype=float).ravel(), self.problem.T)
        ks = np.minimum((ss // h).astype(int), N - 1)
        fr = ss - ks * h
        out = np.empty((ss.size, n, n))
        tol = 1e-12 * h
        at_left = fr <= tol
        at_right = (h - fr <= tol) & ~at_left
        out[at_left] = self.Xn[ks[at_left]]
        out[at_right] = self.Xn[(ks[at_right] + 1) % N]
        inner = ~(at_left | at_right)
        for k in np.unique(ks[inner]):
            idx = np.flatnonzero(inner & (ks == k))
            idx = idx[np.argsort(-fr[idx], kind="stable")]  # backwards from t_{k+1}
            Phis = np.stack(self.chain(int(k), list(k * h + fr[idx])))
            out[idx] = _mobius(Phis, self.Xn[(k + 1) % N], n)
        return self.problem.unscale_X(out)

    def K_many(self, ss: np.ndarray) -> np.ndarray:
        """Control-form gains ``R^-1 B' X`` at times ``ss`` (batched)."""
        ss = np.mod(np.asarray(ss, dtype=float).ravel(), self.problem.T)
        Xs = self.X_many(ss)
        if self.problem.m == 0:
            return np.zeros((ss.size, 0, self.problem.n))
        _, b, _, r = self.problem._coeff_batch(ss, scaled=False)
        return np.linalg.solve(r, np.swapaxes(b, 1, 2) @ Xs)


def _care_core(problem: _CareProblem, N: int, opts: dict):
    """Half-interval transition factors on the uniform grid of ``N`` intervals."""
    T = problem.T
    h = T / N
    tk = h * np.arange(N)
    mid = tk + 0.5 * h
    ta = np.concatenate([tk, tk + h])
    tb = np.concatenate([mid, mid])
    Phi, M = _transitions_adaptive(problem, ta, tb, opts["rtol"], opts["max_substeps"])
    F = Phi[:N]  # Phi(m_k, t_k)
    E = Phi[N:]  # Phi(m_k, t_{k+1})
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        nrm = np.linalg.norm(Phi, ord=2, axis=(1, 2)) if np.all(np.isfinite(Phi)) else np.inf
        growth = float(np.max(np.log(nrm)))
    return F, E, M, growth


def periodic_care(
    A: Any,
    B: Any,
    Q: Any,
    R: Any,
    period_s: float,
    *,
    kind: str = "control",
    n_intervals: int | None = None,
    method: str = "auto",
    **options: Any,
) -> PeriodicCareSolution:
    """Periodic stabilising solution of a continuous-time Riccati differential equation.

    Parameters
    ----------
    A, B, Q, R : callable or array_like
        ``T``-periodic coefficients, either callables ``t -> array`` (``t`` in s; they are
        only ever called with ``0 <= t <= period_s``) or constant arrays.

        * ``kind="control"``: ``A`` (n, n) in 1/s, ``B`` (n, m), ``Q`` (n, n) symmetric
          (positive semidefinite in the usual LQR setting; indefinite is allowed if a
          stabilising solution exists), ``R`` (m, m) symmetric positive definite. Solves
          ``-dX/dt = A'X + XA - X B R^-1 B' X + Q``.
        * ``kind="filter"``: pass ``A`` (n, n), ``C`` (p, n) — the measurement matrix itself,
          **not** its transpose —, ``W`` (n, n) process-noise intensity and ``V`` (p, p)
          measurement-noise intensity (positive definite) in the four slots. Solves
          ``dP/dt = A P + P A' - P C' V^-1 C P + W``.

          Duality: with ``s = -t`` and ``Xd(s) = P(-s)`` the filter equation becomes
          ``-dXd/ds = Ad'Xd + Xd Ad - Xd Bd Rd^-1 Bd' Xd + Qd`` with
          ``Ad(s) = A(-s)'``, ``Bd(s) = C(-s)'``, ``Qd(s) = W(-s)``, ``Rd(s) = V(-s)``: a
          *backward* control Riccati equation of the time-reversed, transposed system. It is
          solved as such and mapped back, ``P(t) = Xd(-t mod T)``, ``L(t) = Kd(-t)'``. The
          closed loops satisfy ``Ad - Bd Kd = (A - L C)(-s)'`` and have the same Floquet
          multipliers.
    period_s : float
        Period ``T`` in s (> 0).
    kind : {"control", "filter"}
        See above.
    n_intervals : int, optional
        Number ``N`` of shooting intervals (uniform nodes ``t_k = k T / N``). By default it is
        chosen automatically: from the logarithmic-norm bound ``T max||sym H||_2 /
        (2 growth_target)`` (at least ``min_intervals``), refined until every half-interval
        transition factor satisfies ``ln ||Phi||_2 <= growth_target`` (or ``max_intervals`` is
        reached; ``info["growth_target_met"]`` tells). Put discontinuities of the coefficients
        on nodes by choosing ``N``.
    method : {"auto", "collapse", "collapse-propagate"}
        ``"collapse"``: ``X`` at every node from the stable deflating subspace of its own
        collapsed cyclic pencil product (most robust, ``O(N^2 n^3)``).
        ``"collapse-propagate"``: at ``t_0`` only, then backward Möbius propagation over the
        interval transitions (stable direction, ``O(N n^3)``). ``"auto"``: ``"collapse"`` if
        ``N <= auto_collapse_max`` (128) else ``"collapse-propagate"``.
    **options
        ``rtol`` (1e-12, relative accuracy of each transition matrix), ``growth_target`` (2.0),
        ``min_intervals`` (8), ``max_intervals`` (2048), ``max_substeps`` (16384),
        ``boundary_tol`` (1e-8: monodromy eigenvalues with ``|ln|mu|| <= boundary_tol`` are
        treated as on the unit circle), ``cond_max`` (1e14: largest admissible condition number
        of ``U1``), ``check_periodic`` (True: compare the coefficients at ``0`` and ``T``),
        ``periodic_rtol`` (1e-8), ``symmetry_rtol`` (1e-8), ``residual_samples`` (32, number of
        intervals where the residual is sampled), ``auto_collapse_max`` (128), ``balance``
        (True: constant symplectic diagonal balancing of ``H``).

    Returns
    -------
    PeriodicCareSolution
        ``X(t)`` / ``K(t)`` for any ``t``, node samples, closed-loop Floquet multipliers,
        residual and node-defect checks.

    Raises
    ------
    ConfigError
        Wrong shapes, non-symmetric ``Q``/``R``, ``R`` not positive definite, non-periodic
        coefficients, bad options.
    SolverError
        No stabilising solution exists (monodromy eigenvalues on the unit circle: a boundary
        mode uncontrollable/unobservable; or ``U1`` singular: not stabilisable), or the
        integration did not converge.

    Notes
    -----
    ``X`` is in units of the cost per squared state unit, ``K`` in input units per state unit,
    times in s. The multipliers are the eigenvalues of the collapsed product of the closed-loop
    half-interval maps ``x(m_k) = (F11 + F12 X_k) x(t_k) = (E11 + E12 X_{k+1}) x(t_{k+1})``;
    the stable eigenvalues of the Hamiltonian monodromy (``info["hamiltonian_multipliers"]``)
    are the same numbers computed another way.
    """
    if kind not in ("control", "filter"):
        raise ConfigError(f"kind must be 'control' or 'filter', got {kind!r}")
    if method not in _METHODS:
        raise ConfigError(f"method must be one of {_METHODS}, got {method!r}")
    try:
        T = float(period_s)
    except (TypeError, ValueError):
        raise ConfigError(
            f"period_s must be a positive number of seconds, got {period_s!r}"
        ) from None
    if not (math.isfinite(T) and T > 0):
        raise ConfigError(f"period_s must be a positive finite number of seconds, got {T!r}")
    opts = _check_options(options, _CARE_DEFAULTS, "periodic_care")
    if n_intervals is not None:
        if isinstance(n_intervals, bool) or int(n_intervals) != n_intervals or n_intervals < 1:
            raise ConfigError(f"n_intervals must be a positive integer, got {n_intervals!r}")
        n_intervals = int(n_intervals)

    problem = _CareProblem(A, B, Q, R, T, kind, opts)
    n = problem.n

    # ---- transition matrices on a grid fine enough that no factor grows too much -------------
    refinements = 0
    if n_intervals is not None:
        N = n_intervals
        F, E, Msub, growth = _care_core(problem, N, opts)
    else:
        # start from the logarithmic-norm bound ||Phi(t + h, t)|| <= exp(h max ||sym H||_2)
        ss = np.array([0.0]) if problem.is_const else T * (np.arange(16) + 0.5) / 16
        Hs = problem.ham(ss)
        rho = float(np.max(np.abs(np.linalg.eigvalsh(_sym(Hs)))))
        N0 = math.ceil(T * rho / (2.0 * opts["growth_target"]))
        N = int(min(max(N0, opts["min_intervals"]), opts["max_intervals"]))
        while True:
            F, E, Msub, growth = _care_core(problem, N, opts)
            if growth <= opts["growth_target"] or N >= opts["max_intervals"]:
                break
            ratio = growth / opts["growth_target"] if math.isfinite(growth) else 8.0
            factor = 2 ** max(1, math.ceil(math.log2(ratio)))
            N = int(min(opts["max_intervals"], N * factor))
            refinements += 1

    used = method
    if method == "auto":
        used = "collapse" if N <= opts["auto_collapse_max"] else "collapse-propagate"

    h = T / N
    hsub = 0.5 * h / np.maximum(Msub[:N], Msub[N:])
    bt = opts["boundary_tol"]
    cmax = opts["cond_max"]

    # ---- stable subspace(s) of the collapsed monodromy pencil(s) ------------------------------
    Xn = np.empty((N, n, n))
    conds = []
    asyms = []
    if used == "collapse":
        Ec, Fc = _collapse_batched(E, F)
        lam0 = None
        for s in range(N):
            Xn[s], c, a, lam = _node_solution(Fc[s], Ec[s], n, f"t = {s * h:g} s", bt, cmax)
            conds.append(c)
            asyms.append(a)
            if s == 0:
                lam0 = lam
        # node defect: X_k against the Möbius image of X_{k+1} over interval k
        Xnext = np.roll(Xn, -1, axis=0)
        Phi_back = np.linalg.solve(F, E)  # Phi(t_k, t_{k+1})
        Xprop = _mobius(Phi_back, Xnext, n)
        defect = float(np.max(_fnorm(Xprop - Xn) / np.maximum(_fnorm(Xn), 1e-300)))
    else:
        Ec0, Fc0 = (E[0], F[0]) if N == 1 else _collapse_one(list(E), list(F), 0)
        Xn[0], c, a, lam0 = _node_solution(Fc0, Ec0, n, "t = 0 s", bt, cmax)
        conds.append(c)
        asyms.append(a)
        Phi_back = np.linalg.solve(F, E)
        Xcur = Xn[0]
        for k in range(N - 1, 0, -1):
            Xcur = _mobius(Phi_back[k], Xcur, n)
            Xn[k] = Xcur
        X0p = _mobius(Phi_back[0], Xn[1] if N > 1 else Xn[0], n)
        defect = float(np.linalg.norm(X0p - Xn[0]) / max(np.linalg.norm(Xn[0]), 1e-300))

    # ---- closed-loop multipliers from the closed-loop half-interval maps ---------------------
    Xnext = np.roll(Xn, -1, axis=0)
    Gf = F[:, :n, :n] + F[:, :n, n:] @ Xn  # x(m_k) = Gf x(t_k)
    Gb = E[:, :n, :n] + E[:, :n, n:] @ Xnext  # x(m_k) = Gb x(t_{k+1})
    if N == 1:
        Ecl, Fcl = Gb[0], Gf[0]
    else:
        Ecl, Fcl = _collapse_one(list(Gb), list(Gf), 0)
    mult = _pencil_eigvals(Fcl, Ecl)

    interp = _CareInterpolant(problem, N, Xn, hsub)

    # ---- a-posteriori residual of the differential equation ----------------------------------
    n_res = min(N, int(opts["residual_samples"]))
    ks = np.unique(np.linspace(0, N - 1, n_res).round().astype(int)) if n_res > 0 else []
    res_max = 0.0
    for k in ks:
        t0 = k * h + 0.4 * h
        # small enough for the truncation error, large enough that round-off in X stays
        # negligible when the intervals are short (fast dynamics, slowly varying X)
        dl = min(h / 16.0, max(h / 128.0, T / 4096.0))
        js = np.arange(6, -7, -1)  # t0 + j dl, j = 6 .. -6 (backwards from t_{k+1})
        Phis = np.stack(interp.chain(int(k), list(t0 + js * dl)))
        Xs = dict(zip(js.tolist(), _mobius(Phis, Xn[(k + 1) % N], n), strict=True))

        # sixth-order central differences with steps dl and 2 dl, Richardson to eighth order
        d1, d2 = (sum(w * (Xs[j * st] - Xs[-j * st]) for j, w in _FD6) / (60.0 * st * dl)
                  for st in (1, 2))
        Xdot = (64.0 * d1 - d2) / 63.0
        res_max = max(res_max, problem.residual(t0, problem.unscale_X(Xs[0]),
                                                problem.unscale_X(Xdot)))

    Xu = problem.unscale_X(Xn)
    Kn = np.stack([problem.gain(k * h, Xu[k]) for k in range(N)])

    hm = np.asarray(lam0)
    info = {
        "hamiltonian_multipliers": hm[np.argsort(-np.abs(hm))],
        "max_half_interval_growth": growth,
        "max_cond_U1": float(max(conds)),
        "max_asymmetry": float(max(asyms)),
        "substeps": Msub.copy(),
        "grid_refinements": refinements,
        "growth_target_met": bool(growth <= opts["growth_target"]),
        "residual_samples": len(ks),
    }

    t_grid = h * np.arange(N)
    if kind == "filter":
        idx = (-np.arange(N)) % N  # t_k corresponds to dual node s_{(N-k) mod N}
        X_grid = Xu[idx]
        K_grid = np.swapaxes(Kn[idx], 1, 2)
    else:
        X_grid = Xu
        K_grid = Kn
    return PeriodicCareSolution(
        kind=kind,
        period_s=T,
        t_grid=t_grid,
        X_grid=X_grid,
        K_grid=K_grid,
        closed_loop_multipliers=mult,
        residual=float(res_max),
        node_defect=defect,
        n_intervals=N,
        method=used,
        info=info,
        _interp=interp,
    )


# ------------------------------------------------------------------------------------------------
# discrete time
# ------------------------------------------------------------------------------------------------


def _as_sequence(value: Any, name: str) -> list[np.ndarray] | np.ndarray:
    """A list of 2-D arrays (a periodic sequence) or a single 2-D array (constant)."""
    if isinstance(value, np.ndarray):
        if value.ndim == 3:
            return [_as_matrix(v, f"{name}[{k}]", "") for k, v in enumerate(value)]
        return _as_matrix(value, name, "")
    if isinstance(value, (list, tuple)):
        if len(value) == 0:
            raise ConfigError(f"{name} is an empty sequence")
        return [_as_matrix(v, f"{name}[{k}]", "") for k, v in enumerate(value)]
    return _as_matrix(value, name, "")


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
                f"{_match_text(parts or [nR])}"
            )
        if Q[k].shape != exp_q:
            raise ConfigError(f"{nQ}[{k}] has shape {Q[k].shape}, expected {exp_q} to match {nA}")


def _check_sym(mats: list[np.ndarray], name: str, rtol: float, psd: bool) -> list[np.ndarray]:
    out = []
    for k, mat in enumerate(mats):
        scale = max(float(np.max(np.abs(mat))) if mat.size else 0.0, np.finfo(float).tiny)
        if mat.size and np.max(np.abs(mat - mat.T)) > rtol * scale:
            raise ConfigError(f"{name}[{k}] is not symmetric")
        ms = _sym(mat)
        if psd and ms.size and np.min(np.linalg.eigvalsh(ms)) < -1e3 * _EPS * scale * len(ms):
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
        if dr.size and dr.min() <= 1e3 * _EPS * max(dr.max(), np.finfo(float).tiny):
            raise SolverError(
                "the input matrix [-B; R] is rank deficient at some step (R singular on a "
                "direction that B does not reach): the Riccati equation is ill-posed"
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
    np.fill_diagonal(M, 0.0)
    if not np.any(M) or not np.all(np.isfinite(M)):
        return None
    _, (sca, _) = sla.matrix_balance(M, permute=False, separate=True)
    lg = np.log2(sca)
    d = 2.0 ** (-np.round((lg[n:] - lg[:n]) / 2.0))
    return None if np.all(d == 1.0) else d


def _dare_step(a, b, q, r, Xn):
    """One backward Riccati step ``X_k = Ric_k(X_{k+1})`` and the gain ``K_k``."""
    bx = b.T @ Xn
    G = r + bx @ b
    K = np.linalg.solve(G, bx @ a)
    Xk = q + a.T @ Xn @ a - (a.T @ bx.T) @ K
    return _sym(Xk), K, G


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
    if method not in _METHODS:
        raise ConfigError(f"method must be one of {_METHODS}, got {method!r}")
    opts = _check_options(options, _DARE_DEFAULTS, "periodic_dare")
    names = ("A", "B", "Q", "R") if kind == "control" else ("A", "C", "W", "V")
    seqs = {nm: _as_sequence(v, nm) for nm, v in zip(names, (A, B, Q, R), strict=True)}
    N, s = _broadcast_sequences(seqs)
    uA, uB, uQ, uR = (s[nm] for nm in names)
    _validate_dare(uA, uB, uQ, uR, names, kind)
    uQ = _check_sym(uQ, names[2], opts["symmetry_rtol"], psd=False)
    uR = _check_sym(uR, names[3], opts["symmetry_rtol"], psd=True)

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
            Ec, Fc = _collapse_batched(np.stack(Epen), np.stack(Fpen))
        else:
            pairs = [_collapse_one(Epen, Fpen, st) if N > 1 else (Epen[0], Fpen[0])
                     for st in range(N)]
            Ec = [p[0] for p in pairs]
            Fc = [p[1] for p in pairs]
        for st in range(N):
            Xs[st], c, a, lam = _node_solution(Fc[st], Ec[st], ns[st], f"k = {st}", bt, cmax)
            conds.append(c)
            asyms.append(a)
            if st == 0:
                lam0 = lam
    else:
        Ec0, Fc0 = _collapse_one(Epen, Fpen, 0) if N > 1 else (Epen[0], Fpen[0])
        Xs[0], c, a, lam0 = _node_solution(Fc0, Ec0, ns[0], "k = 0", bt, cmax)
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
            ev = np.linalg.eigvalsh(_sym(G))
            if ev.min() <= 1e2 * _EPS * max(ev.max(), np.finfo(float).tiny):
                raise SolverError(
                    f"R_k + B_k' X_(k+1) B_k is not positive definite at k = {k} (min "
                    f"eigenvalue {ev.min():.2e}): the optimal gain is not defined"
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
        mult = _pencil_eigvals(Acl[0], np.eye(Acl[0].shape[0]))
    else:
        Ecl, Fcl = _collapse_one([np.eye(a.shape[0]) for a in Acl], Acl, 0)
        mult = _pencil_eigvals(Fcl, Ecl)

    hm = np.asarray(lam0)
    info = {
        "hamiltonian_eigenvalues": hm[np.argsort(-np.abs(hm))],
        "max_cond_U1": float(max(conds)),
        "max_asymmetry": float(max(asyms)),
        "node_defect": defect,
    }
    return PeriodicDareSolution(
        kind=kind,
        X=Xout,
        K=Kout,
        closed_loop_multipliers=mult,
        residual=float(res),
        M=Mout,
        method=used,
        info=info,
    )
