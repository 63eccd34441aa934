"""Floquet analysis of linear periodic systems ``x'(t) = A(t) x(t)``, ``A(t + T) = A(t)``.

The transition matrix over one period (the monodromy) is the product of the transition matrices
of many short intervals, each the product of fixed-size Magnus steps on Gauss–Legendre nodes
(order 6 or 4, :mod:`saddlectl.linalg.magnus`; batched Padé-13 exponential of the Magnus
exponent). The Floquet multipliers are the eigenvalues of that product, obtained from the
periodic Schur decomposition of the interval factors (:mod:`saddlectl.linalg.periodic_schur`)
without multiplying them out: their log-moduli, hence the growth rates, stay accurate even when a
multiplier is ``exp(-2000)`` (which underflows) or when growing and decaying modes differ by more
than ``1/eps``. ``method="direct"`` multiplies the factors and calls ``numpy.linalg.eigvals``
instead (for comparison; it loses every multiplier smaller than about ``eps * max|multiplier|``).

:func:`floquet` analyses one system; :func:`floquet_batch` many systems of the same size at once
(one vectorised evaluation of all their ``A(t)``, the Magnus steps of all of them in a few array
operations, a per-system :class:`FloquetStatus` instead of an exception for a failing system).

Balancing (``balance=True``, the default): the state is first rescaled by a constant diagonal
similarity ``y = D^-1 x`` of powers of 2 (:func:`saddlectl.linalg.balance.balancing_scales` on 64
samples of ``A(t)``), kept only when it lowers ``max_t ||A(t)||_2``. Multipliers are invariant
under it and the scaling is exact, but the step rule below and the exponentials then no longer
depend on the units of the state: a saddle written in SI (positions in m, velocities in m/s) has
``||A|| ~ omega^2 ~ 1e13 /s`` although its motion evolves on ``1/omega ~ 1 us``; balanced, the
rule asks for ``~ T omega / 0.05`` steps instead of ``T omega^2 / 0.05``. The factors and the
monodromy are returned in the coordinates of ``A`` (``D F_y D^-1``, exact).

Accuracy: the Magnus-6 step has local error ``O((h ||A||)^7)``; the default step rule
``h max||A||_2 <= 0.05`` (balanced norm) gives multipliers/exponents to ~1e-10 relative on smooth
problems (Mathieu, Markus–Yamabe, Vinograd, rotating-frame test systems, see
``tests/test_floquet.py``). A double (Jordan) multiplier, e.g. on a Mathieu stability edge, is
only determined to about the square root of that accuracy; ``trace(monodromy)`` stays accurate
there.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from saddlectl.errors import ConfigError, SolverError, show_value
from saddlectl.linalg.balance import balancing_scales
from saddlectl.linalg.expm import expm_batch
from saddlectl.linalg.magnus import (
    MAGNUS4_NODES,
    MAGNUS6_NODES,
    magnus4_exponent,
    magnus6_exponent,
    transition_product,
)
from saddlectl.linalg.periodic_schur import PeriodicSchur, periodic_schur

__all__ = [
    "FloquetBatchResult",
    "FloquetResult",
    "FloquetStatus",
    "floquet",
    "floquet_batch",
    "lti_multipliers",
    "register_system_batch",
    "transition_factors",
]

_METHODS = ("periodic_schur", "direct")
_INTEGRATORS = {"magnus6": (MAGNUS6_NODES, magnus6_exponent),
                "magnus4": (MAGNUS4_NODES, magnus4_exponent)}
_MAX_AUTO_STEPS = 2_000_000
_MAX_AUTO_FACTORS = 50_000
_CHUNK_STEPS = 16_384  # Magnus steps (summed over the systems) evaluated per batch
_STEP_NORM = 0.05  # default h * max||A(t)||_2
_N_SAMPLES = 64  # sample times of A for the step rule and the balancing


class FloquetStatus(enum.Enum):
    """Outcome of the Floquet analysis of one system of a :func:`floquet_batch`."""

    #: multipliers computed
    OK = "ok"
    #: ``A(t)`` was not finite at a sample or node time (results are NaN)
    NONFINITE = "nonfinite"
    #: the periodic QR iteration did not converge (results are NaN)
    NOT_CONVERGED = "not_converged"


# ------------------------------------------------------------------------------ argument checks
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


def _check_int(name: str, value: Any, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ConfigError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_t0(t0: Any) -> float:
    try:
        t0 = float(t0)
    except (TypeError, ValueError):
        raise ConfigError(f"t0_s must be a number (s), got {t0!r}") from None
    if not math.isfinite(t0):
        raise ConfigError(f"t0_s must be finite, got {t0!r}")
    return t0


def _check_common(integrator: str, substeps: int | None, t0: Any) -> tuple[int | None, float]:
    if integrator not in _INTEGRATORS:
        raise ConfigError(f"integrator must be one of {tuple(_INTEGRATORS)}, got {integrator!r}")
    if substeps is not None:
        substeps = _check_int("substeps", substeps)
    return substeps, _check_t0(t0)


def _check_tolerance(stability_tol_per_s: float | None, T: np.ndarray) -> np.ndarray:
    if stability_tol_per_s is None:
        return 1e-8 / T
    tol = float(stability_tol_per_s)
    if not math.isfinite(tol) or tol < 0.0:
        raise ConfigError(f"stability_tol_per_s must be finite and >= 0, got {tol!r}")
    return np.full(T.shape, tol)


# ----------------------------------------------------------------------------------- evaluation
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


def _evaluate_batch(A: Callable, ts: np.ndarray) -> np.ndarray:
    """``A(ts)`` for times (B, m) -> (B, m, n, n), shape-checked (finiteness: :func:`_mark_bad`)."""
    try:
        vals = np.asarray(A(ts), dtype=float)
    except ConfigError:
        raise
    except (TypeError, ValueError, IndexError) as exc:
        raise ConfigError(f"evaluating A(t) failed: {exc}") from exc
    B, m = ts.shape
    if vals.ndim != 4 or vals.shape[:2] != (B, m) or vals.shape[2] != vals.shape[3]:
        raise ConfigError(
            f"A(t) of floquet_batch must return shape (B, m, n, n) for times of shape (B, m) = "
            f"{(B, m)}; got {vals.shape}")
    return vals


def _mark_bad(vals: np.ndarray, bad: np.ndarray) -> np.ndarray:
    """Flag in ``bad`` the systems (axis 0) with non-finite entries and zero them."""
    if np.isfinite(np.sum(vals)):  # cheap test first (a finite sum means finite entries)
        return vals
    finite = np.all(np.isfinite(vals), axis=tuple(range(1, vals.ndim)))
    bad |= ~finite
    return np.where(finite.reshape(-1, *([1] * (vals.ndim - 1))), vals, 0.0)


# ------------------------------------------------------------------------------ discretization
def _norms(samples: np.ndarray) -> np.ndarray:
    """``max_i ||samples[..., i, :, :]||_2`` over the sample axis -2 of a (B, m, n, n) stack."""
    return np.max(np.linalg.norm(samples, ord=2, axis=(-2, -1)), axis=-1)


def _similarity(d: np.ndarray) -> np.ndarray:
    """Entry factors ``d_j / d_i`` of ``D^-1 A D`` for scales d (B, n): shape (B, n, n)."""
    return d[:, None, :] / d[:, :, None]


def _balance(samples: np.ndarray, balance: bool) -> tuple[np.ndarray, np.ndarray]:
    """Scales d (B, n) and the step-rule norms (B,) of (B, m, n, n) samples of A."""
    B, _, n, _ = samples.shape
    norms = _norms(samples)
    d = np.ones((B, n))
    if not balance:
        return d, norms
    for b in range(B):
        db = balancing_scales(samples[b])
        if np.all(db == 1.0):
            continue
        nb = float(_norms(samples[b][None] * _similarity(db[None])[:, None])[0])
        if nb < norms[b]:
            d[b], norms[b] = db, nb
    return d, norms


def _auto_steps(period_norm: float, substeps: int | None, n_intervals: int | None,
                balanced: bool) -> tuple[int, int]:
    """(n_intervals, substeps) from the step rule ``h ||A|| <= _STEP_NORM``."""
    if n_intervals is not None:
        return _check_int("n_intervals", n_intervals), 1 if substeps is None else substeps
    n_steps = max(64, math.ceil(period_norm / _STEP_NORM))
    if n_steps > _MAX_AUTO_STEPS:
        which = "of the balanced system " if balanced else ""
        raise ConfigError(
            f"period_s * max||A(t)|| {which}= {period_norm:.3g} needs {n_steps} Magnus steps; pass "
            "n_intervals (and substeps) explicitly if that is really intended"
        )
    if substeps is None:
        substeps = max(1, math.ceil(n_steps / _MAX_AUTO_FACTORS))
    return math.ceil(n_steps / substeps), substeps


def _factors(A: Callable, T: np.ndarray, t0: float, n_intervals: int, substeps: int,
             integrator: str, d: np.ndarray | None, bad: np.ndarray,
             ) -> tuple[np.ndarray, np.ndarray]:
    """Interval factors (B, K, n, n) of the balanced systems ``D^-1 A D`` and the scales (B, n).

    ``A`` maps times (B, m) to (B, m, n, n); ``d = None`` means no balancing.
    """
    nodes, exponent = _INTEGRATORS[integrator]
    B = T.size
    h = T / (n_intervals * substeps)  # (B,)
    hs = float(h[0]) if np.all(h == h[0]) else h[:, None, None]  # a scalar is faster
    scale = None if d is None or np.all(d == 1.0) else _similarity(d)[:, None, None, None]
    factors = None
    per_chunk = max(1, _CHUNK_STEPS // (substeps * B))  # intervals per chunk (bounded memory)
    for i0 in range(0, n_intervals, per_chunk):
        i1 = min(n_intervals, i0 + per_chunk)
        starts = t0 + h[:, None] * np.arange(i0 * substeps, i1 * substeps)  # (B, M)
        tn = (starts[..., None] + h[:, None, None] * nodes).reshape(B, -1)
        Av = _evaluate_batch(A, tn)
        n = Av.shape[-1]
        if factors is None:
            factors = np.empty((B, n_intervals, n, n))
        elif Av.shape[2:] != factors.shape[2:]:
            raise ConfigError(f"A(t) changed shape from {factors.shape[2:]} to {Av.shape[2:]}")
        Av = Av.reshape(B, i1 - i0, substeps, nodes.size, n, n)
        if scale is not None:
            Av = Av * scale
        # a non-finite A propagates into Omega (a third of the size of Av): test it there
        Om = _mark_bad(exponent(Av, hs), bad)
        steps = expm_batch(Om.reshape(-1, n, n)).reshape(Om.shape)
        factors[:, i0:i1] = transition_product(steps)
    assert factors is not None
    return factors, (np.ones((B, factors.shape[-1])) if d is None else d)


def _single(f: Callable[[np.ndarray], np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
    return lambda ts: _evaluate(f, ts[0])[None]


def _prepare(A: Callable, T: np.ndarray, t0: float, n_intervals, substeps, balance: bool,
             bad: np.ndarray) -> tuple[np.ndarray | None, int, int]:
    """Balancing scales (``None``: not sampled) and the discretization common to all systems."""
    d = None
    norms = np.zeros(T.shape)
    if n_intervals is None or balance:
        ts = t0 + (np.arange(_N_SAMPLES) + 0.5) * (T[:, None] / _N_SAMPLES)
        d, norms = _balance(_mark_bad(_evaluate_batch(A, ts), bad), balance)
    ok = ~bad
    period_norm = float(np.max(T[ok] * norms[ok])) if ok.any() else 0.0
    n_intervals, substeps = _auto_steps(period_norm, substeps, n_intervals,
                                        d is not None and not np.all(d == 1.0))
    return d, n_intervals, substeps


# -------------------------------------------------------------------------------------- results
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
        Periodic Schur form of the *balanced* factors ``D^-1 factors[k] D``,
        ``D = diag(balancing)`` (``None`` for ``method="direct"``); reuse it for invariant
        subspaces (:func:`saddlectl.linalg.periodic_schur.invariant_subspace`): a basis ``U`` of
        the balanced state is ``D U`` in the state of ``A``.
    balancing : ndarray, shape (n,)
        The diagonal ``D`` of the balancing similarity (powers of 2, dimensionless; all ones
        when the system was not rescaled).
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
    balancing: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class FloquetBatchResult:
    """Floquet multipliers of ``B`` periodic systems (see :func:`floquet_batch`).

    Every array has the system index first; a system whose :attr:`status` is not
    :attr:`FloquetStatus.OK` has NaN in its numeric entries (``stable`` False).

    Attributes
    ----------
    period_s : ndarray, shape (B,)
        Periods (s).
    multipliers : ndarray of complex, shape (B, n)
        Floquet multipliers of each system, sorted by descending modulus (ties by descending
        argument). With ``method="direct"`` only those above ``~eps * max|multiplier|`` are
        accurate (the largest always is).
    log_abs_multipliers : ndarray, shape (B, n)
        ``log|multiplier|`` (dimensionless), same order.
    exponents : ndarray of complex, shape (B, n)
        ``log(multiplier) / T`` (1/s), same order.
    growth_rate_per_s : ndarray, shape (B,)
        Largest real part of the exponents (1/s).
    max_abs_multiplier : ndarray, shape (B,)
        Largest multiplier modulus (dimensionless, may be ``inf``).
    stable : ndarray of bool, shape (B,)
        ``growth_rate_per_s < -stability_tol_per_s``.
    stability_tol_per_s : ndarray, shape (B,)
        Tolerances used for :attr:`stable` (1/s).
    monodromy : ndarray, shape (B, n, n)
        Explicit products of the interval factors in the coordinates of ``A`` (may overflow).
    balancing : ndarray, shape (B, n)
        Balancing scales of each system (see :class:`FloquetResult`).
    status : ndarray of FloquetStatus, shape (B,)
        Per-system outcome.
    n_intervals, substeps : int
        Discretisation shared by all systems (``n_intervals * substeps`` Magnus steps a period).
    method : str
        ``"direct"`` or ``"periodic_schur"``.
    n_steps : ndarray of int, shape (B,)
        Magnus steps per period of each system (systems: their own, 0 for a constant one; the
        finest is ``n_intervals * substeps``).
    """

    period_s: np.ndarray
    multipliers: np.ndarray
    log_abs_multipliers: np.ndarray
    exponents: np.ndarray
    growth_rate_per_s: np.ndarray
    max_abs_multiplier: np.ndarray
    stable: np.ndarray
    stability_tol_per_s: np.ndarray
    monodromy: np.ndarray
    balancing: np.ndarray
    status: np.ndarray
    n_intervals: int
    substeps: int
    method: str
    n_steps: np.ndarray


#: batched analyses of system objects by their type (:func:`register_system_batch`)
_SYSTEM_BATCHES: dict[type, Callable[[list], FloquetBatchResult]] = {}


def register_system_batch(system_type: type, batch: Callable[[list], FloquetBatchResult]) -> None:
    """Let :func:`floquet_batch` analyse a sequence of ``system_type`` objects with ``batch(systems)``
    (a :class:`FloquetBatchResult` in their order); the lab-frame ``PeriodicLinearModel`` registers."""
    _SYSTEM_BATCHES[system_type] = batch


def _systems_batch(systems, options: list[str]) -> FloquetBatchResult:
    """:func:`floquet_batch` of a sequence of registered system objects (no options)."""
    systems = list(systems) if isinstance(systems, Sequence) else []
    batch = _SYSTEM_BATCHES.get(type(systems[0])) if systems else None
    if batch is None or any(type(sy) is not type(systems[0]) for sy in systems):
        raise ConfigError(f"systems: expected a non-empty sequence of one registered system type "
                          f"({', '.join(t.__name__ for t in _SYSTEM_BATCHES)}), got {show_value(systems)}")
    if options:
        raise ConfigError(f"floquet_batch of systems takes no options (each system sets its own "
                          f"discretization), got {', '.join(options)}")
    return batch(systems)


# -------------------------------------------------------------------------------- public entry
def _unbalance(factors: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``D F D^-1`` for balanced factors (B, K, n, n) and scales (B, n)."""
    if np.all(d == 1.0):
        return factors
    return factors * (d[:, :, None] / d[:, None, :])[:, None]


def _single_factors(A, period_s, n_intervals, substeps, integrator, t0, vectorized, balance):
    T = _validate_period(period_s)
    substeps, t0 = _check_common(integrator, substeps, t0)
    f = _single(_make_evaluator(A, vectorized))
    Ts = np.array([T])
    bad = np.zeros(1, dtype=bool)
    d, n_intervals, substeps = _prepare(f, Ts, t0, n_intervals, substeps, balance, bad)
    factors, d = _factors(f, Ts, t0, n_intervals, substeps, integrator, d, bad)
    times = t0 + (T / n_intervals) * np.arange(n_intervals + 1)
    times[-1] = t0 + T
    return factors[0], times, d[0]


class TransitionFactors(NamedTuple):
    """Interval transition matrices of one period and the interval boundaries."""

    #: ``Phi(t_{k+1}, t_k)`` (n_intervals, n, n), dimensionless, in the coordinates of ``A``
    factors: np.ndarray
    #: interval boundaries ``t_k`` (n_intervals + 1,) [s]
    times_s: np.ndarray


def transition_factors(
    A: Callable[[float], Any] | Any,
    period_s: float,
    *,
    n_intervals: int | None = None,
    substeps: int | None = None,
    integrator: str = "magnus6",
    t0_s: float = 0.0,
    vectorized: bool = False,
    balance: bool = True,
) -> TransitionFactors:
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
        ``h * max_t ||D^-1 A(t) D||_2 <= 0.05`` (estimated on 64 sample times, ``D`` the
        balancing), at least 64 steps in total; :class:`ConfigError` if that needs more than
        ``2_000_000`` steps.
    substeps : int, optional
        Magnus steps per interval (their product is one factor); total steps
        ``n_intervals * substeps``. Default 1, except when ``n_intervals`` is also automatic
        and the step rule asks for more than 50_000 steps: then steps are grouped so that at
        most 50_000 factors are kept (each factor then spans ``h max||A|| <= ~2``, harmless for
        the periodic Schur accuracy).
    integrator : {"magnus6", "magnus4"}
        Sixth-order (3 Gauss nodes) or fourth-order (2 Gauss nodes) Magnus method.
    t0_s : float
        Start time (s).
    vectorized : bool
        If true, ``A`` is called once with a 1-D array of times and must return shape
        ``(m, n, n)``.
    balance : bool
        Integrate the balanced system ``D^-1 A D`` (see the module docstring); the factors are
        returned in the coordinates of ``A`` either way.

    Returns
    -------
    factors : ndarray, shape (K, n, n)
        ``factors[k] = Phi(t_{k+1}, t_k)``.
    times_s : ndarray, shape (K + 1,)
        Interval boundaries (s).
    """
    factors, times, d = _single_factors(A, period_s, n_intervals, substeps, integrator, t0_s,
                                        vectorized, balance)
    return TransitionFactors(_unbalance(factors[None], d[None])[0], times)


def _spectrum(factors: np.ndarray, method: str):
    """(log_abs, arg, multipliers, schur) of the cyclic product of one system's factors."""
    if method == "periodic_schur":
        schur = periodic_schur(factors)
        return np.asarray(schur.log_abs), np.asarray(schur.arg), schur.eigenvalues, schur
    mono = transition_product(factors)
    if not np.all(np.isfinite(mono)):
        raise ConfigError(
            "method='direct': the explicit monodromy overflowed; use method='periodic_schur'")
    mult = np.linalg.eigvals(mono).astype(complex)
    with np.errstate(divide="ignore"):
        log_abs = np.log(np.abs(mult))
    return log_abs, np.angle(mult), mult, None


def _sort(log_abs: np.ndarray, arg: np.ndarray, mult: np.ndarray):
    order = np.lexsort((-arg, -log_abs), axis=-1)
    return tuple(np.take_along_axis(np.asarray(x), order, axis=-1) for x in (log_abs, arg, mult))


def floquet(
    A: Callable[[float], Any] | Any,
    period_s: float,
    *,
    n_intervals: int | None = None,
    substeps: int | None = None,
    method: str = "periodic_schur",
    integrator: str = "magnus6",
    t0_s: float = 0.0,
    vectorized: bool = False,
    balance: bool = True,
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
    n_intervals, substeps, integrator, t0_s, vectorized, balance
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
    tol = float(_check_tolerance(stability_tol_per_s, np.array([T]))[0])
    balanced, times, d = _single_factors(A, T, n_intervals, substeps, integrator, t0_s, vectorized,
                                         balance)
    factors = _unbalance(balanced[None], d[None])[0]
    monodromy = transition_product(factors)
    log_abs, arg, mult, schur = _spectrum(balanced, method)
    log_abs, arg, mult = _sort(log_abs, arg, mult)
    growth = float(np.max(log_abs)) / T
    with np.errstate(over="ignore"):
        max_abs = float(np.exp(np.max(log_abs)))
    return FloquetResult(
        period_s=T,
        monodromy=monodromy,
        multipliers=mult,
        log_abs_multipliers=log_abs,
        exponents=(log_abs + 1j * arg) / T,
        growth_rate_per_s=growth,
        max_abs_multiplier=max_abs,
        stable=bool(growth < -tol),
        stability_tol_per_s=tol,
        method=method,
        factors=factors,
        times_s=times,
        schur=schur,
        balancing=d,
    )


def floquet_batch(
    A: Callable[[np.ndarray], Any] | Sequence[Any],
    period_s=None,
    *,
    n_intervals: int | None = None,
    substeps: int | None = None,
    method: str = "direct",
    integrator: str = "magnus6",
    t0_s: float = 0.0,
    balance: bool = True,
    stability_tol_per_s: float | None = None,
) -> FloquetBatchResult:
    """Floquet multipliers of ``B`` periodic systems ``x_b' = A_b(t) x_b`` of the same size at once.

    The method of :func:`floquet`, vectorised over the systems: one call of ``A`` per chunk of
    Magnus steps evaluates every system, the Magnus exponents and exponentials of all systems are
    computed together, and each system is integrated over its own period with the same number
    of steps. A system whose ``A`` is not finite, or whose periodic QR iteration fails, gets a
    :class:`FloquetStatus` instead of aborting the batch.

    ``floquet_batch(systems)`` analyses system objects of a registered type (:func:`register_system_batch`:
    the lab-frame ``PeriodicLinearModel`` of a map column), each with its own period and steps.

    Parameters
    ----------
    A : callable or sequence of systems
        ``A(t)`` with ``t`` an array of times of shape ``(B, m)`` (s; row ``b`` for system ``b``),
        returning the system matrices (1/s), shape ``(B, m, n, n)``; or a sequence of systems (then
        without ``period_s`` and options).
    period_s : array_like, shape (B,)
        Periods ``T_b`` (s), finite and > 0 (for a callable ``A``).
    n_intervals, substeps : int, optional
        Discretisation shared by all systems (see :func:`transition_factors`); the automatic
        step rule uses the largest ``T_b max_t ||D_b^-1 A_b(t) D_b||_2`` of the batch.
    method : {"direct", "periodic_schur"}
        ``"direct"`` (default): eigenvalues of each explicit monodromy -- the largest multiplier,
        what a stability map records, is accurate whatever the spread of the others; a
        monodromy that overflows falls back to the periodic Schur form of its factors.
        ``"periodic_schur"``: every system from the periodic Schur form (all multipliers
        accurate, slower).
    integrator, t0_s, balance
        See :func:`transition_factors` (``t0_s`` in s, common to all systems).
    stability_tol_per_s : float, optional
        Margin for :attr:`FloquetBatchResult.stable` (1/s); default ``1e-8 / T_b``.

    Returns
    -------
    FloquetBatchResult

    Raises
    ------
    ConfigError
        Bad periods or options, or ``A`` returning the wrong shape (a per-system problem --
        non-finite values -- is a status, not an error).
    """
    if period_s is None and not callable(A):
        defaults = {"n_intervals": None, "substeps": None, "method": "direct", "integrator": "magnus6",
                    "t0_s": 0.0, "balance": True, "stability_tol_per_s": None}
        given = dict(zip(defaults, (n_intervals, substeps, method, integrator, t0_s, balance,
                                    stability_tol_per_s), strict=True))
        return _systems_batch(A, [k for k, v in given.items() if v != defaults[k]])
    try:
        T = np.atleast_1d(np.asarray(period_s, dtype=float))
    except (TypeError, ValueError):
        raise ConfigError(f"period_s must be an array of positive periods (s), got {period_s!r}"
                          ) from None
    if T.ndim != 1 or T.size == 0 or not np.all(np.isfinite(T)) or np.any(T <= 0.0):
        raise ConfigError(f"period_s must be a non-empty 1-D array of finite periods > 0 (s), "
                          f"got {period_s!r}")
    if method not in _METHODS:
        raise ConfigError(f"method must be one of {_METHODS}, got {method!r}")
    if not callable(A):
        raise ConfigError(f"A must be a callable t (B, m) -> (B, m, n, n), got {A!r}")
    substeps, t0 = _check_common(integrator, substeps, t0_s)
    tol = _check_tolerance(stability_tol_per_s, T)
    B = T.size
    bad = np.zeros(B, dtype=bool)
    d, n_intervals, substeps = _prepare(A, T, t0, n_intervals, substeps, balance, bad)
    balanced, d = _factors(A, T, t0, n_intervals, substeps, integrator, d, bad)
    n = d.shape[1]
    mono_balanced = transition_product(balanced)
    failed = bad.copy()
    direct = ~bad
    if method == "direct":
        direct &= np.all(np.isfinite(mono_balanced), axis=(1, 2))
    else:
        direct[:] = False
    if direct.all():  # the common case of a map: one eigvals call, no copies
        mult = np.linalg.eigvals(mono_balanced).astype(complex)
        with np.errstate(divide="ignore"):
            log_abs = np.log(np.abs(mult))
        arg = np.angle(mult)
    else:
        log_abs, arg = np.full((B, n), -np.inf), np.zeros((B, n))
        mult = np.zeros((B, n), dtype=complex)
        if direct.any():
            mult[direct] = np.linalg.eigvals(mono_balanced[direct])
            with np.errstate(divide="ignore"):
                log_abs[direct] = np.log(np.abs(mult[direct]))
            arg[direct] = np.angle(mult[direct])
        for b in np.flatnonzero(~bad & ~direct):  # periodic Schur (requested, or overflow)
            try:
                log_abs[b], arg[b], mult[b], _ = _spectrum(balanced[b], "periodic_schur")
            except SolverError:
                failed[b] = True
    log_abs, arg, mult = _sort(log_abs, arg, mult)
    status = np.full(B, FloquetStatus.OK, dtype=object)
    if failed.any():
        status[failed & ~bad] = FloquetStatus.NOT_CONVERGED
        status[bad] = FloquetStatus.NONFINITE
        log_abs[failed], arg[failed], mult[failed] = np.nan, np.nan, np.nan
    top = log_abs[:, 0]
    growth = top / T
    with np.errstate(over="ignore"):
        max_abs = np.exp(top)
    return FloquetBatchResult(
        period_s=T, multipliers=mult, log_abs_multipliers=log_abs,
        exponents=(log_abs + 1j * arg) / T[:, None], growth_rate_per_s=growth,
        max_abs_multiplier=max_abs, stable=~failed & (growth < -tol), stability_tol_per_s=tol,
        monodromy=_unbalance(mono_balanced[:, None], d)[:, 0], balancing=d, status=status,
        n_intervals=n_intervals, substeps=substeps, method=method,
        n_steps=np.full(B, n_intervals * substeps))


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
