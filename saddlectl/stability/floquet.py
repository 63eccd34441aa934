"""Floquet analysis of linear periodic systems ``x'(t) = A(t) x(t)``, ``A(t + T) = A(t)``.

The transition matrix over one period (the monodromy) is the product of the transition matrices
of many short intervals, each computed with a fixed-step Magnus integrator on Gauss–Legendre
nodes (order 4 or 6; batched Padé-13 exponential of the Magnus exponent). The Floquet
multipliers are the eigenvalues of that product, obtained from the periodic Schur decomposition
of the interval factors (:mod:`saddlectl.linalg.periodic_schur`) without multiplying them out:
their log-moduli, hence the growth rates, stay accurate even when a multiplier is ``exp(-2000)``
(which underflows) or when growing and decaying modes differ by more than ``1/eps``.
``method="direct"`` multiplies the factors and calls ``numpy.linalg.eigvals`` instead (for
comparison; it loses every multiplier smaller than about ``eps * max|multiplier|``).

Accuracy: the Magnus-6 step has local error ``O((h ||A||)^7)``; the default step rule
``h max||A|| <= 0.05`` gives multipliers/exponents to ~1e-10 relative on smooth problems
(Mathieu, Markus–Yamabe, Vinograd, rotating-frame test systems, see ``tests/test_floquet.py``).
A double (Jordan) multiplier, e.g. on a Mathieu stability edge, is only determined to about the
square root of that accuracy; ``trace(monodromy)`` stays accurate there.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from saddlectl.errors import ConfigError
from saddlectl.linalg.expm import expm_batch as _expm_batch
from saddlectl.linalg.periodic_schur import PeriodicSchur, periodic_schur

__all__ = ["FloquetResult", "floquet", "lti_multipliers", "transition_factors"]

_METHODS = ("periodic_schur", "direct")
_INTEGRATORS = ("magnus6", "magnus4")
_MAX_AUTO_STEPS = 2_000_000
_MAX_AUTO_FACTORS = 50_000
_CHUNK_STEPS = 16_384  # Magnus steps evaluated per batch
_STEP_NORM = 0.05  # default h * max||A(t)||_2

# Gauss-Legendre nodes on [0, 1]
_NODES = {
    "magnus4": np.array([0.5 - math.sqrt(3.0) / 6.0, 0.5 + math.sqrt(3.0) / 6.0]),
    "magnus6": np.array([0.5 - math.sqrt(15.0) / 10.0, 0.5, 0.5 + math.sqrt(15.0) / 10.0]),
}

# Pade [13/13] scaling-and-squaring exponential (Higham 2005), batched on stacked matmul (the
# per-matrix BLAS calls of scipy.linalg.expm are very slow for tiny matrices on a busy machine).
def _is_casadi_function(A: Any) -> bool:
    try:
        import casadi
    except ImportError:  # pragma: no cover - casadi is a hard dependency
        return False
    return isinstance(A, casadi.Function)


def _validate_period(period_s: float) -> float:
    try:
        T = float(period_s)
    except (TypeError, ValueError):
        raise ConfigError(f"period_s must be a positive number (s), got {period_s!r}") from None
    if not math.isfinite(T) or T <= 0.0:
        raise ConfigError(f"period_s must be finite and > 0 (s), got {period_s!r}")
    return T


def _make_evaluator(A: Any, vectorized: bool) -> Callable[[np.ndarray], np.ndarray]:
    """Return f(times (m,)) -> (m, n, n) float array for a callable or a casadi.Function."""
    if _is_casadi_function(A):
        import casadi

        if A.n_in() != 1 or A.size_in(0) != (1, 1):
            raise ConfigError(
                f"casadi.Function A must have one scalar input t, got {A.n_in()} inputs "
                f"of sizes {[A.size_in(i) for i in range(A.n_in())]}"
            )
        if A.n_out() < 1:
            raise ConfigError("casadi.Function A has no output")
        r, c = A.size_out(0)
        if r != c:
            raise ConfigError(f"casadi.Function A must return a square matrix, got {r}x{c}")

        def f_casadi(ts: np.ndarray) -> np.ndarray:
            m = ts.size
            out = A.map(m)(casadi.DM(ts.reshape(1, m)))
            if isinstance(out, (list, tuple)):
                out = out[0]
            arr = np.array(out, dtype=float).reshape(r, m, r)  # horizontal blocks
            return arr.transpose(1, 0, 2)

        return f_casadi
    if not callable(A):
        raise ConfigError(f"A must be a callable t -> (n, n) array or a casadi.Function, got {A!r}")
    if vectorized:

        def f_vec(ts: np.ndarray) -> np.ndarray:
            return np.asarray(A(ts), dtype=float)

        return f_vec

    def f_loop(ts: np.ndarray) -> np.ndarray:
        return np.stack([np.asarray(A(float(t)), dtype=float) for t in ts])

    return f_loop


def _evaluate(f: Callable[[np.ndarray], np.ndarray], ts: np.ndarray) -> np.ndarray:
    try:
        vals = f(ts)
    except ConfigError:
        raise
    except (TypeError, ValueError, IndexError) as exc:
        raise ConfigError(f"evaluating A(t) failed: {exc}") from exc
    if vals.ndim != 3 or vals.shape[0] != ts.size or vals.shape[1] != vals.shape[2]:
        raise ConfigError(
            f"A(t) must return a square (n, n) matrix (shape (m, n, n) when vectorized); "
            f"got an array of shape {vals.shape} for {ts.size} times"
        )
    if not np.all(np.isfinite(vals)):
        bad = ts[~np.all(np.isfinite(vals), axis=(1, 2))][0]
        raise ConfigError(f"A(t) is not finite at t = {bad!r} s")
    return vals


def _magnus_exponents(Av: np.ndarray, h: float, integrator: str) -> np.ndarray:
    """Magnus exponents of N steps from A at the Gauss nodes, Av shape (N, s, n, n)."""

    def comm(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
        return X @ Y - Y @ X

    if integrator == "magnus4":
        A1, A2 = Av[:, 0], Av[:, 1]
        return 0.5 * h * (A1 + A2) + (math.sqrt(3.0) / 12.0) * h * h * comm(A2, A1)
    A1, A2, A3 = Av[:, 0], Av[:, 1], Av[:, 2]
    a1 = h * A2
    a2 = (math.sqrt(15.0) * h / 3.0) * (A3 - A1)
    a3 = (10.0 * h / 3.0) * (A3 - 2.0 * A2 + A1)
    C1 = comm(a1, a2)
    C2 = (-1.0 / 60.0) * comm(a1, 2.0 * a3 + C1)
    return a1 + a3 / 12.0 + (1.0 / 240.0) * comm(-20.0 * a1 - a3 + C1, a2 + C2)


def _check_int(name: str, value: Any, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ConfigError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _product(factors: np.ndarray) -> np.ndarray:
    M = np.eye(factors.shape[1])
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        for F in factors:
            M = F @ M
    return M


@dataclass(frozen=True, eq=False)
class FloquetResult:
    """Floquet multipliers and exponents of a linear periodic system.

    Attributes
    ----------
    period_s : float
        Period ``T`` of ``A(t)`` (s).
    monodromy : ndarray, shape (n, n)
        Explicit product of the interval transition matrices, ``Phi(t0 + T, t0)``. Formed in plain
        floating point: entries may overflow to ``inf`` or lose all information about strongly
        damped modes; never use it to judge stability of badly conditioned systems.
    multipliers : ndarray of complex, shape (n,)
        Floquet multipliers (eigenvalues of the monodromy), sorted by descending modulus (ties by
        descending argument). A multiplier whose modulus is below the smallest double is ``0``; use
        :attr:`log_abs_multipliers` / :attr:`exponents` then.
    log_abs_multipliers : ndarray, shape (n,)
        ``log|multiplier|`` (dimensionless), same order, accurate also when the multiplier
        under/overflows.
    exponents : ndarray of complex, shape (n,)
        Floquet exponents ``log(multiplier) / T`` (1/s), same order. The real part is the growth
        rate of the mode (1/s); the imaginary part is the principal argument divided by ``T``
        (rad/s, defined modulo ``2 pi / T``).
    growth_rate_per_s : float
        Largest real part of the exponents (1/s).
    max_abs_multiplier : float
        Largest multiplier modulus (``exp(growth_rate_per_s * T)``; may be ``inf``).
    stable : bool
        Asymptotic stability: ``growth_rate_per_s < -stability_tol_per_s``. A conservative system
        (e.g. the undamped Mathieu equation inside its stability region) is *not* reported stable.
    stability_tol_per_s : float
        Tolerance used for :attr:`stable` (1/s).
    method : str
        ``"periodic_schur"`` or ``"direct"``.
    factors : ndarray, shape (K, n, n)
        Interval transition matrices; ``factors[k]`` maps ``x(t_k)`` to ``x(t_{k+1})``.
    times_s : ndarray, shape (K + 1,)
        Interval boundaries ``t_k`` (s), ``times_s[0] = t0``, ``times_s[-1] = t0 + T``.
    schur : PeriodicSchur or None
        Periodic Schur form of ``factors`` (``None`` for ``method="direct"``); reuse it for
        invariant subspaces (:func:`saddlectl.linalg.periodic_schur.invariant_subspace`).
    """

    period_s: float
    monodromy: np.ndarray
    multipliers: np.ndarray
    log_abs_multipliers: np.ndarray
    exponents: np.ndarray
    growth_rate_per_s: float
    max_abs_multiplier: float
    stable: bool
    stability_tol_per_s: float
    method: str
    factors: np.ndarray
    times_s: np.ndarray
    schur: PeriodicSchur | None = None


def transition_factors(
    A: Callable[[float], Any] | Any,
    period_s: float,
    *,
    n_intervals: int | None = None,
    substeps: int | None = None,
    integrator: str = "magnus6",
    t0: float = 0.0,
    vectorized: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Transition matrices of ``x' = A(t) x`` over ``n_intervals`` equal intervals of one period.

    Parameters
    ----------
    A : callable or casadi.Function
        ``A(t) -> (n, n)`` array for a time ``t`` in s (units of ``A``: 1/s); or a
        ``casadi.Function`` with one scalar input and one ``n x n`` first output (evaluated at all
        nodes in one mapped call).
    period_s : float
        Period ``T`` (s), finite and > 0.
    n_intervals : int, optional
        Number of factors ``K``. Default: chosen so that each Magnus step satisfies
        ``h * max_t ||A(t)||_2 <= 0.05`` (estimated on 64 sample times), at least 64 steps
        in total; :class:`ConfigError` if that needs more than ``2_000_000`` steps.
    substeps : int, optional
        Magnus steps per interval (their product is one factor); total steps
        ``n_intervals * substeps``. Default 1, except when ``n_intervals`` is also automatic
        and the step rule asks for more than 50_000 steps: then steps are grouped so that at
        most 50_000 factors are kept (each factor then spans ``h max||A|| <= ~2``, harmless for
        the periodic Schur accuracy).
    integrator : {"magnus6", "magnus4"}
        Sixth-order (3 Gauss nodes) or fourth-order (2 Gauss nodes) Magnus method.
    t0 : float
        Start time (s).
    vectorized : bool
        If true, ``A`` is called once with a 1-D array of times and must return shape
        ``(m, n, n)``.

    Returns
    -------
    factors : ndarray, shape (K, n, n)
        ``factors[k] = Phi(t_{k+1}, t_k)``.
    times_s : ndarray, shape (K + 1,)
        Interval boundaries (s).
    """
    T = _validate_period(period_s)
    if integrator not in _INTEGRATORS:
        raise ConfigError(f"integrator must be one of {_INTEGRATORS}, got {integrator!r}")
    if substeps is not None:
        substeps = _check_int("substeps", substeps)
    try:
        t0 = float(t0)
    except (TypeError, ValueError):
        raise ConfigError(f"t0 must be a number (s), got {t0!r}") from None
    if not math.isfinite(t0):
        raise ConfigError(f"t0 must be finite, got {t0!r}")
    f = _make_evaluator(A, vectorized)
    if n_intervals is None:
        ts = t0 + (np.arange(64) + 0.5) * (T / 64.0)
        L = float(np.max(np.linalg.norm(_evaluate(f, ts), ord=2, axis=(1, 2))))
        n_steps = max(64, math.ceil(T * L / _STEP_NORM))
        if n_steps > _MAX_AUTO_STEPS:
            raise ConfigError(
                f"period_s * max||A(t)|| = {T * L:.3g} needs {n_steps} Magnus steps; pass "
                "n_intervals (and substeps) explicitly if that is really intended"
            )
        if substeps is None:
            substeps = max(1, math.ceil(n_steps / _MAX_AUTO_FACTORS))
        n_intervals = math.ceil(n_steps / substeps)
    elif substeps is None:
        substeps = 1
    n_intervals = _check_int("n_intervals", n_intervals)
    N = n_intervals * substeps
    h = T / N
    c = _NODES[integrator]
    factors = None
    per_chunk = max(1, _CHUNK_STEPS // substeps)  # intervals per chunk (bounded memory)
    for i0 in range(0, n_intervals, per_chunk):
        i1 = min(n_intervals, i0 + per_chunk)
        starts = t0 + h * np.arange(i0 * substeps, i1 * substeps)
        tn = (starts[:, None] + h * c[None, :]).ravel()
        Av = _evaluate(f, tn)
        n = Av.shape[1]
        if factors is None:
            factors = np.empty((n_intervals, n, n))
        elif Av.shape[1:] != factors.shape[1:]:
            raise ConfigError(f"A(t) changed shape from {factors.shape[1:]} to {Av.shape[1:]}")
        Av = Av.reshape(-1, c.size, n, n)
        steps = _expm_batch(_magnus_exponents(Av, h, integrator))
        steps = steps.reshape(i1 - i0, substeps, n, n)
        F = steps[:, 0]
        for j in range(1, substeps):
            F = steps[:, j] @ F
        factors[i0:i1] = F
    assert factors is not None
    times = t0 + (T / n_intervals) * np.arange(n_intervals + 1)
    times[-1] = t0 + T
    return factors, times


def floquet(
    A: Callable[[float], Any] | Any,
    period_s: float,
    *,
    n_intervals: int | None = None,
    substeps: int | None = None,
    method: str = "periodic_schur",
    integrator: str = "magnus6",
    t0: float = 0.0,
    vectorized: bool = False,
    stability_tol_per_s: float | None = None,
) -> FloquetResult:
    """Floquet multipliers and exponents of ``x'(t) = A(t) x(t)`` with ``A(t + T) = A(t)``.

    Parameters
    ----------
    A : callable or casadi.Function
        System matrix ``A(t)`` (1/s) as a function of time ``t`` (s); see
        :func:`transition_factors`.
    period_s : float
        Period ``T`` (s), finite and > 0 (for the rotating saddle trap, ``pi / Omega``).
    n_intervals, substeps, integrator, t0, vectorized
        Discretisation, see :func:`transition_factors`.
    method : {"periodic_schur", "direct"}
        ``"periodic_schur"`` (default): eigenvalues from the periodic Schur form of the interval
        factors, never forming the product. ``"direct"``: ``numpy.linalg.eigvals`` of the explicit
        monodromy (inaccurate for multipliers below ``eps * max|multiplier|``).
    stability_tol_per_s : float, optional
        Margin for :attr:`FloquetResult.stable` (1/s). Default ``1e-8 / T``, i.e. a multiplier
        modulus must be below ``1 - 1e-8`` for the system to be called stable.

    Returns
    -------
    FloquetResult

    Raises
    ------
    ConfigError
        Non-positive or non-finite period, ``A`` not returning a square finite matrix, bad
        ``n_intervals``/``substeps``/``method``/``integrator``.
    SolverError
        The periodic QR iteration failed to converge.
    """
    T = _validate_period(period_s)
    if method not in _METHODS:
        raise ConfigError(f"method must be one of {_METHODS}, got {method!r}")
    if stability_tol_per_s is None:
        tol = 1e-8 / T
    else:
        tol = float(stability_tol_per_s)
        if not math.isfinite(tol) or tol < 0.0:
            raise ConfigError(f"stability_tol_per_s must be finite and >= 0, got {tol!r}")
    factors, times = transition_factors(
        A,
        T,
        n_intervals=n_intervals,
        substeps=substeps,
        integrator=integrator,
        t0=t0,
        vectorized=vectorized,
    )
    monodromy = _product(factors)
    schur = None
    if method == "periodic_schur":
        schur = periodic_schur(factors)
        log_abs = schur.log_abs
        arg = schur.arg
        mult = schur.eigenvalues
    else:
        if not np.all(np.isfinite(monodromy)):
            raise ConfigError(
                "method='direct': the explicit monodromy overflowed; use method='periodic_schur'"
            )
        mult = np.linalg.eigvals(monodromy).astype(complex)
        with np.errstate(divide="ignore"):
            log_abs = np.log(np.abs(mult))
        arg = np.angle(mult)
    order = np.lexsort((-arg, -log_abs))
    log_abs = np.asarray(log_abs)[order]
    arg = np.asarray(arg)[order]
    mult = np.asarray(mult)[order]
    exponents = (log_abs + 1j * arg) / T
    growth = float(np.max(log_abs)) / T
    with np.errstate(over="ignore"):
        max_abs = float(np.exp(np.max(log_abs)))
    return FloquetResult(
        period_s=T,
        monodromy=monodromy,
        multipliers=mult,
        log_abs_multipliers=log_abs,
        exponents=exponents,
        growth_rate_per_s=growth,
        max_abs_multiplier=max_abs,
        stable=bool(growth < -tol),
        stability_tol_per_s=tol,
        method=method,
        factors=factors,
        times_s=times,
        schur=schur,
    )


def lti_multipliers(A: Any, period_s: float) -> np.ndarray:
    """Floquet multipliers of a constant system ``x' = A x`` regarded as ``T``-periodic.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Constant system matrix (1/s).
    period_s : float
        Period ``T`` (s), > 0.

    Returns
    -------
    ndarray of complex, shape (n,)
        ``exp(eig(A) * T)``, sorted by descending modulus.
    """
    T = _validate_period(period_s)
    M = np.asarray(A, dtype=float)
    if M.ndim != 2 or M.shape[0] != M.shape[1] or M.shape[0] < 1:
        raise ConfigError(f"A must be a square (n, n) matrix, got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ConfigError("A contains nan or inf")
    lam = np.linalg.eigvals(M).astype(complex) * T
    order = np.lexsort((-lam.imag, -lam.real))
    with np.errstate(over="ignore", under="ignore"):
        return np.exp(lam[order])
