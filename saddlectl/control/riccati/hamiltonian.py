"""The continuous periodic Riccati problem as a Hamiltonian system, and its transition matrices.

:class:`CareProblem` holds the coefficients of a periodic CARE in control form (the filter form
mapped to it by duality, see :func:`saddlectl.control.riccati.periodic_care`), validates them
(shapes, symmetry, definiteness, periodicity), applies a constant symplectic diagonal balancing
``diag(D^-1, D) H diag(D, D^-1)`` (powers of 2; :func:`saddlectl.linalg.balance.balancing_scales`)
and evaluates ``H(t) = [[A, -S], [-Q, -A']]``, ``S = B R^-1 B'`` (1/s) in batches.
:func:`adaptive_transitions` integrates ``dz/dt = H(t) z`` with the sixth-order Magnus step of
:mod:`saddlectl.linalg.magnus` (Blanes, Casas & Ros, BIT 40 (2000) 434–450; exactly symplectic up to
round-off), refining the step count until a Richardson estimate of the relative error is below
``rtol``. Times in s, ``A`` in 1/s.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from saddlectl.control.riccati.common import as_matrix, fnorm, match_text, sym
from saddlectl.errors import ConfigError, SolverError, SolverStatus
from saddlectl.linalg.balance import balancing_scales
from saddlectl.linalg.magnus import magnus6_nodes, magnus6_step, transition_product

__all__ = ["CareProblem", "Coefficient", "adaptive_transitions", "magnus_transition"]


class Coefficient:
    """A constant matrix or a callable ``t -> matrix`` with shape checking.

    Parameters
    ----------
    value : array_like or callable
        The matrix, or ``t -> matrix`` with ``t`` in s (units of the coefficient).
    name : str
        Its name in messages (``"A"``, ``"B"``, ...).
    """

    def __init__(self, value: Any, name: str):
        self.name = name
        if callable(value):
            self.fun: Callable[[float], Any] | None = value
            self.const = None
        else:
            self.fun = None
            self.const = as_matrix(value, name, "")

    @property
    def is_const(self) -> bool:
        """True for a constant matrix, False for a callable."""
        return self.fun is None

    def raw(self, t: float) -> np.ndarray:
        """The matrix at time ``t`` [s] as given (shape and type checked, not scaled)."""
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
        return as_matrix(val, f"{self.name}(t)", f" at t = {t:g} s")


class CareProblem:
    """Continuous periodic Riccati problem in control form (after the filter duality map).

    For ``kind="filter"`` with user data ``(A, C, W, V)`` the control-form coefficients at
    (dual) time ``s`` are ``A(tau)'``, ``C(tau)'``, ``W(tau)``, ``V(tau)`` with
    ``tau = (-s) mod T``.

    Parameters
    ----------
    A, B, Q, R : array_like or callable
        Coefficients as given to :func:`~saddlectl.control.riccati.periodic_care` (``A`` in 1/s).
    period_s : float
        Period ``T`` (s).
    kind : {"control", "filter"}
    opts : dict
        The checked options of ``periodic_care`` (``symmetry_rtol``, ``check_periodic``,
        ``periodic_rtol``, ``balance``).
    """

    def __init__(self, A, B, Q, R, period_s: float, kind: str, opts: dict):
        self.kind = kind
        self.T = period_s
        names = ("A", "B", "Q", "R") if kind == "control" else ("A", "C", "W", "V")
        self.names = names
        self.cA, self.cB, self.cQ, self.cR = (
            Coefficient(v, nm) for v, nm in zip((A, B, Q, R), names, strict=True)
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
        ss = np.array([0.0]) if self.is_const else self.T * np.arange(n_samples) / n_samples
        self.d = balancing_scales(self._ham_batch(ss), symplectic=True)

    def unscale_X(self, Xs: np.ndarray) -> np.ndarray:
        """Balanced -> original coordinates, ``X = D^-1 X_s D^-1``."""
        return Xs / (self.d[:, None] * self.d[None, :])

    # -- user-form evaluation with validation ---------------------------------------------------
    def user(self, tau: float):
        """The user's coefficients ``(A, B, Q, R)`` (filter: ``(A, C, W, V)``) at user time ``tau`` [s],
        shapes checked."""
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
                f"{match_text(parts or [nR])} (at t = {tau:g} s)"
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
        return sym(mats)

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
        """User time of control-form time ``s``: ``s`` (control) or ``(-s) mod T`` (filter)."""
        if self.kind == "control":
            return s
        return float(np.mod(-s, self.T))

    def coeffs(self, s: float):
        """Control-form ``(A, B, Q, R)`` at control-form time ``s``."""
        a, b, q, r = self.user(self.tau(s))
        if self.kind == "filter":
            return a.T, b.T, q, r
        return a, b, q, r

    def coeff_batch(self, ss: np.ndarray, scaled: bool = True):
        """Control-form ``(A, B, Q, R)`` stacked over the times ``ss`` (s), validated.

        ``scaled``: in the balanced coordinates (``A -> D^-1 A D``, ``B -> D^-1 B``,
        ``Q -> D Q D``), else in the user's.
        """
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
        a, b, q, r = self.coeff_batch(ss)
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
        """Hamiltonian matrices ``[[A, -S], [-Q, -A']]`` (scaled) at control-form times ``ss``, shape
        ``ss.shape + (2n, 2n)``."""
        ss = np.asarray(ss, dtype=float)
        d = 2 * self.n
        if self._H0 is not None:
            return np.broadcast_to(self._H0, (*ss.shape, d, d))
        return self._ham_batch(ss.ravel()).reshape((*ss.shape, d, d))

    def gain(self, s: float, X: np.ndarray) -> np.ndarray:
        """``K = R^-1 B' X`` in original coordinates (``X`` unscaled)."""
        if self.m == 0:
            return np.zeros((0, self.n))
        _, b, _, r = self.coeff_batch(np.array([s]), scaled=False)
        return np.linalg.solve(r[0], b[0].T @ X)

    def residual(self, s: float, X: np.ndarray, Xdot: np.ndarray) -> float:
        """Relative residual of the control-form equation in original coordinates."""
        ss = np.array([s])
        a, b, q, r = self.coeff_batch(ss, scaled=False)
        S = self._s_batch(b, r, ss)[0]
        a, q = a[0], q[0]
        lin = a.T @ X + X @ a
        quad = X @ S @ X
        res = Xdot + lin - quad + q
        den = (np.linalg.norm(Xdot) + np.linalg.norm(lin) + np.linalg.norm(quad)
               + np.linalg.norm(q))
        return float(np.linalg.norm(res) / den) if den > 0 else float(np.linalg.norm(res))


def magnus_transition(problem: CareProblem, ta: np.ndarray, tb: np.ndarray, M: int) -> np.ndarray:
    """Hamiltonian transition matrices ``Phi(tb, ta)`` from ``M`` equal Magnus-6 steps.

    Parameters
    ----------
    problem : CareProblem
    ta, tb : ndarray, shape (K,)
        Start and end times of ``K`` segments (control-form time, s); ``tb < ta`` integrates
        backwards.
    M : int
        Steps per segment.

    Returns
    -------
    ndarray, shape (K, 2n, 2n)
        ``Phi(tb, ta)`` of the balanced Hamiltonian (dimensionless).
    """
    h = (tb - ta) / M  # (K,)
    starts = ta[:, None] + h[:, None] * np.arange(M)[None, :]
    H = problem.ham(magnus6_nodes(starts, h[:, None]))  # (K, M, 3, d, d)
    return transition_product(magnus6_step(H, h[:, None]))


def _magnus_fixed(problem: CareProblem, ta: np.ndarray, tb: np.ndarray,
                  M: np.ndarray) -> np.ndarray:
    out = np.empty((ta.size, 2 * problem.n, 2 * problem.n))
    for mval in np.unique(M):
        idx = np.flatnonzero(M == mval)
        out[idx] = magnus_transition(problem, ta[idx], tb[idx], int(mval))
    return out


def adaptive_transitions(problem: CareProblem, ta: np.ndarray, tb: np.ndarray,
                          rtol: float, max_substeps: int) -> tuple[np.ndarray, np.ndarray]:
    """Transition matrices ``Phi(tb, ta)`` to a relative accuracy ``rtol``.

    The Magnus step count of each segment is refined until the Richardson estimate
    ``||Phi_b - Phi_a|| / ((M_b / M_a)^6 - 1)`` of the relative error of the finer one is at most
    ``rtol``. The next step count is predicted from the sixth-order error law (at most four times
    the current one) instead of plain doubling.

    Parameters
    ----------
    problem : CareProblem
    ta, tb : ndarray, shape (K,)
        Segment ends (control-form time, s).
    rtol : float
        Relative accuracy (dimensionless).
    max_substeps : int
        Largest admissible step count per segment.

    Returns
    -------
    Phi : ndarray, shape (K, 2n, 2n)
        Transition matrices (dimensionless).
    M : ndarray of int, shape (K,)
        Accepted step counts.

    Raises
    ------
    SolverError
        ``max_substeps`` steps do not reach ``rtol``.
    """
    K = ta.size
    Ma = np.ones(K, dtype=int)
    Pa = _magnus_fixed(problem, ta, tb, Ma)
    Mb = 2 * Ma
    Pb = _magnus_fixed(problem, ta, tb, Mb)
    done = np.zeros(K, dtype=bool)
    while True:
        with np.errstate(over="ignore", invalid="ignore"):
            err = (fnorm(Pb - Pa) / np.maximum(fnorm(Pb), 1e-300)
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
                "max_substeps, or check the coefficients for discontinuities inside intervals",
                status=SolverStatus.NOT_CONVERGED
            )
        Pn = _magnus_fixed(problem, ta[idx], tb[idx], Mn)
        Pa[idx], Ma[idx] = Pb[idx], Mb[idx]
        Pb[idx], Mb[idx] = Pn, Mn
    return Pb, Mb
