"""Periodic continuous-time Riccati equation (periodic CARE): :func:`periodic_care`.

Control form (``kind="control"``)::

    -dX/dt = A(t)' X + X A(t) - X B(t) R(t)^-1 B(t)' X + Q(t),   X(t + T) = X(t),

with ``A - B K`` exponentially stable, ``K = R^-1 B' X``. Filter form (``kind="filter"``), the
Kalman–Bucy covariance::

    dP/dt = A(t) P + P A(t)' - P C(t)' V(t)^-1 C(t) P + W(t),    P(t + T) = P(t),

with ``A - L C`` exponentially stable, ``L = P C' V^-1``, solved by duality.

Method (continuous time)
------------------------
Multiple shooting on the Hamiltonian system ``dz/dt = H(t) z``, ``H = [[A, -S], [-Q, -A']]``,
``S = B R^-1 B'``, after a constant symplectic diagonal balancing ``diag(D^-1, D) H diag(D, D^-1)``
(powers of 2; the periodic analogue of the balancing in
:func:`scipy.linalg.solve_continuous_are`). The period is cut into ``N`` uniform intervals
``[t_k, t_{k+1}]``; each interval's transition is represented as a *pencil* ``E_k z_{k+1} = F_k z_k`` with
``F_k = Phi(m_k, t_k)`` and ``E_k = Phi(m_k, t_{k+1})`` (``m_k`` the interval midpoint: integrated
forwards and backwards to the midpoint, so no factor carries more than half an interval of
growth). The factors come from the sixth-order Magnus integrator on Gauss–Legendre nodes of
:mod:`saddlectl.linalg.magnus` (Blanes, Casas & Ros, BIT 40 (2000) 434–450; exactly symplectic up
to round-off; :mod:`saddlectl.control.riccati.hamiltonian`) whose step count is refined until a
Richardson estimate of the relative error is below ``rtol``. Unless ``n_intervals`` is given,
``N`` starts from the logarithmic-norm bound and is refined until no half-interval factor has
``ln ||Phi||_2 > growth_target``.

The cyclic product of the ``N`` pencils (the Hamiltonian monodromy at node ``k``) is *never
formed*: it is collapsed into one ``2n x 2n`` pencil by orthogonal transformations
(:mod:`saddlectl.linalg.pencils`; P. Benner and R. Byers, "Evaluating products of matrix pencils
and collapsing matrix products", Numer. Linear Algebra Appl. 8 (2001) 357–380), with the rows of
the accumulated pencil ``[E, F]`` re-orthonormalised after every step (a left multiplication, so
the relation is unchanged). The re-orthonormalisation matters in practice: without it the
collapsed pencil lost the slow modes completely (relative error O(1) in ``X``) as soon as the
monodromy spanned more than ``1/eps`` (fast and slow modes within one period, e.g. the
cheap-control double integrator of the tests); with orthonormal rows the pencil stays a
well-scaled basis of the graph ``{(z_0, z_N)}`` of the monodromy and those cases are solved to
~1e-14. The stable deflating subspace ``span [U1; U2]`` of the collapsed pencil is computed with
the reordered QZ decomposition (:func:`scipy.linalg.ordqz`) and ``X(t_k) = U2 U1^-1``; if ``U1``
is ill-conditioned (badly scaled ``X``) the QZ step is repeated once on the pencil rescaled by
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
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from saddlectl.control.riccati.common import (
    METHODS,
    check_options,
    fnorm,
    mobius,
    node_solution,
    sym,
)
from saddlectl.control.riccati.hamiltonian import CareProblem, adaptive_transitions, magnus_transition
from saddlectl.errors import ConfigError
from saddlectl.linalg.pencils import collapse_all_starts, collapse_pencils, pencil_eigvals

__all__ = ["PeriodicCareSolution", "periodic_care"]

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

_FD6 = ((1, 45.0), (2, -9.0), (3, 1.0))  # f'(0) ~ sum_j w_j (f(j) - f(-j)) / 60


@dataclass(frozen=True)
class PeriodicCareSolution:
    """Periodic stabilising solution of a continuous-time Riccati differential equation.

    Read like :class:`~saddlectl.control.riccati.dare.PeriodicDareSolution`: callables of the time
    ``X(t)``, ``K(t)`` (``L(t)``) plus the node arrays ``X_grid``, ``K_grid`` (``L_grid``).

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

    @property
    def L_grid(self) -> np.ndarray:
        """Alias of :attr:`K_grid`."""
        return self.K_grid

    def closed_loop_floquet(self, **kwargs: Any) -> Any:
        """Independent Floquet analysis of the closed loop with :func:`saddlectl.stability.floquet`.

        Calls ``saddlectl.stability.floquet(A_cl, period_s, vectorized=True, **kwargs)``
        with ``A_cl(t) = A - B K`` (control) or ``A - L C`` (filter), evaluated from the
        Möbius interpolant (:meth:`closed_loop_matrix`), and returns its ``FloquetResult``. This
        integrates the closed loop independently of the transition matrices behind
        :attr:`closed_loop_multipliers`. Imported lazily; raises :class:`ImportError` if that
        module is not available.
        """
        from saddlectl.stability.floquet_analysis import floquet

        kwargs.setdefault("vectorized", True)
        return floquet(self.closed_loop_matrix, self.period_s, **kwargs)

    def closed_loop_matrix(self, t: float | Sequence[float] | np.ndarray) -> np.ndarray:
        """``A - B K(t)`` (control) or ``A - L(t) C`` (filter) in 1/s, for scalar or array ``t``."""
        ts = np.asarray(t, dtype=float)
        ss = self._map_time(np.atleast_1d(ts).ravel())
        a, b, _, _ = self._interp.problem.coeff_batch(ss, scaled=False)
        acl = a - b @ self._interp.K_many(ss)
        # control form: A - B K; filter form: the dual closed loop is (A - L C)(t)'.
        if self.kind == "filter":
            acl = np.swapaxes(acl, 1, 2)
        return acl[0] if ts.ndim == 0 else acl.reshape((*ts.shape, *acl.shape[1:]))


class _CareInterpolant:
    """Node values (balanced coordinates) plus exact Möbius propagation (control-form time)."""

    def __init__(self, problem: CareProblem, N: int, Xn: np.ndarray, hsub: np.ndarray):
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
            step = magnus_transition(self.problem, np.array([start]), np.array([tgt]), M)[0]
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
            out[idx] = mobius(Phis, self.Xn[(k + 1) % N], n)
        return self.problem.unscale_X(out)

    def K_many(self, ss: np.ndarray) -> np.ndarray:
        """Control-form gains ``R^-1 B' X`` at times ``ss`` (batched)."""
        ss = np.mod(np.asarray(ss, dtype=float).ravel(), self.problem.T)
        Xs = self.X_many(ss)
        if self.problem.m == 0:
            return np.zeros((ss.size, 0, self.problem.n))
        _, b, _, r = self.problem.coeff_batch(ss, scaled=False)
        return np.linalg.solve(r, np.swapaxes(b, 1, 2) @ Xs)


def _care_core(problem: CareProblem, N: int, opts: dict):
    """Half-interval transition factors on the uniform grid of ``N`` intervals."""
    T = problem.T
    h = T / N
    tk = h * np.arange(N)
    mid = tk + 0.5 * h
    ta = np.concatenate([tk, tk + h])
    tb = np.concatenate([mid, mid])
    Phi, M = adaptive_transitions(problem, ta, tb, opts["rtol"], opts["max_substeps"])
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
    if method not in METHODS:
        raise ConfigError(f"method must be one of {METHODS}, got {method!r}")
    try:
        T = float(period_s)
    except (TypeError, ValueError):
        raise ConfigError(
            f"period_s must be a positive number of seconds, got {period_s!r}"
        ) from None
    if not (math.isfinite(T) and T > 0):
        raise ConfigError(f"period_s must be a positive finite number of seconds, got {T!r}")
    opts = check_options(options, _CARE_DEFAULTS, "periodic_care")
    if n_intervals is not None:
        if isinstance(n_intervals, bool) or int(n_intervals) != n_intervals or n_intervals < 1:
            raise ConfigError(f"n_intervals must be a positive integer, got {n_intervals!r}")
        n_intervals = int(n_intervals)

    problem = CareProblem(A, B, Q, R, T, kind, opts)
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
        rho = float(np.max(np.abs(np.linalg.eigvalsh(sym(Hs)))))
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
        Ec, Fc = collapse_all_starts(E, F)
        lam0 = None
        for s in range(N):
            Xn[s], c, a, lam = node_solution(Fc[s], Ec[s], n, f"t = {s * h:g} s", bt, cmax)
            conds.append(c)
            asyms.append(a)
            if s == 0:
                lam0 = lam
        # node defect: X_k against the Möbius image of X_{k+1} over interval k
        Xnext = np.roll(Xn, -1, axis=0)
        Phi_back = np.linalg.solve(F, E)  # Phi(t_k, t_{k+1})
        Xprop = mobius(Phi_back, Xnext, n)
        defect = float(np.max(fnorm(Xprop - Xn) / np.maximum(fnorm(Xn), 1e-300)))
    else:
        Ec0, Fc0 = (E[0], F[0]) if N == 1 else collapse_pencils(list(E), list(F), 0)
        Xn[0], c, a, lam0 = node_solution(Fc0, Ec0, n, "t = 0 s", bt, cmax)
        conds.append(c)
        asyms.append(a)
        Phi_back = np.linalg.solve(F, E)
        Xcur = Xn[0]
        for k in range(N - 1, 0, -1):
            Xcur = mobius(Phi_back[k], Xcur, n)
            Xn[k] = Xcur
        X0p = mobius(Phi_back[0], Xn[1] if N > 1 else Xn[0], n)
        defect = float(np.linalg.norm(X0p - Xn[0]) / max(np.linalg.norm(Xn[0]), 1e-300))

    # ---- closed-loop multipliers from the closed-loop half-interval maps ---------------------
    Xnext = np.roll(Xn, -1, axis=0)
    Gf = F[:, :n, :n] + F[:, :n, n:] @ Xn  # x(m_k) = Gf x(t_k)
    Gb = E[:, :n, :n] + E[:, :n, n:] @ Xnext  # x(m_k) = Gb x(t_{k+1})
    if N == 1:
        Ecl, Fcl = Gb[0], Gf[0]
    else:
        Ecl, Fcl = collapse_pencils(list(Gb), list(Gf), 0)
    mult = pencil_eigvals(Fcl, Ecl)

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
        Xs = dict(zip(js.tolist(), mobius(Phis, Xn[(k + 1) % N], n), strict=True))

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
