"""Tests of saddlectl.stability.floquet_analysis on literature cases with exactly known answers."""

import math

import casadi
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from scipy.special import mathieu_a, mathieu_b

from saddlectl.errors import ConfigError
from saddlectl.linalg import PeriodicSchur
from saddlectl.stability import floquet as floquet_from_package
from saddlectl.stability.floquet_analysis import (
    FloquetBatchResult,
    FloquetResult,
    FloquetStatus,
    floquet,
    floquet_batch,
    lti_multipliers,
    transition_factors,
)

PI = math.pi


def mathieu(a, q, mu=0.0):
    """x'' + 2 mu x' + (a - 2 q cos 2t) x = 0 as a first-order system (period pi), vectorised."""

    def A(t):
        t = np.asarray(t, dtype=float)
        out = np.zeros((*t.shape, 2, 2))
        out[..., 0, 1] = 1.0
        out[..., 1, 0] = -(a - 2.0 * q * np.cos(2.0 * t))
        out[..., 1, 1] = -2.0 * mu
        return out

    return A


def markus_yamabe(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[-1 + 1.5 * c * c, 1 - 1.5 * c * s], [-1 - 1.5 * s * c, -1 + 1.5 * s * s]])


def vinograd(t):
    c2, s2, s12 = np.cos(6 * t) ** 2, np.sin(6 * t) ** 2, np.sin(12 * t)
    return np.array(
        [
            [-1 - 9 * c2 + 6 * s12, 12 * c2 + 4.5 * s12],
            [-12 * s2 + 4.5 * s12, -1 - 9 * s2 - 6 * s12],
        ]
    )


AXIS = np.array([1.0, 2.0, 2.0]) / 3.0
SKEW = np.array([[0, -AXIS[2], AXIS[1]], [AXIS[2], 0, -AXIS[0]], [-AXIS[1], AXIS[0], 0]])


def rotating_frame(D, period):
    """A(t) = P D P^T + P' P^T with P(t) = exp(w t SKEW) a rotation of period `period`.

    X(t) = P(t) exp(D t) P(0)^T solves X' = A X, so the monodromy is exp(D T): exponents are
    exactly the entries of D.
    """
    D = np.diag(np.asarray(D, dtype=float))
    w = 2 * PI / period

    def A(t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        th = w * t
        P = (
            np.eye(3)
            + np.sin(th)[:, None, None] * SKEW
            + (1 - np.cos(th))[:, None, None] * (SKEW @ SKEW)
        )
        return P @ D @ P.transpose(0, 2, 1) + w * SKEW

    return A


# --------------------------------------------------------------------------------------------
# integrator


@pytest.mark.parametrize(("integrator", "order"), [("magnus4", 4), ("magnus6", 6)])
def test_magnus_convergence_order(integrator, order):
    A = mathieu(1.3, 0.7)
    sol = solve_ivp(
        lambda t, y: (A(t) @ y.reshape(2, 2)).ravel(),
        [0.0, PI],
        np.eye(2).ravel(),
        method="DOP853",
        rtol=1e-13,
        atol=1e-14,
    )
    ref = sol.y[:, -1].reshape(2, 2)
    errs = []
    for n in (16, 32, 64):
        F, times = transition_factors(A, PI, n_intervals=n, integrator=integrator, vectorized=True)
        assert F.shape == (n, 2, 2) and times[0] == 0.0 and times[-1] == PI
        M = np.eye(2)
        for f in F:
            M = f @ M
        errs.append(np.abs(M - ref).max())
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(rates - order) < 0.3), (errs, rates)


# --------------------------------------------------------------------------------------------
# Mathieu equation


@pytest.mark.parametrize(
    ("kind", "m", "q"),
    [("a", 0, 1.5), ("a", 1, 0.4), ("b", 1, 1.5), ("b", 2, 3.0), ("a", 3, 2.0), ("b", 3, 0.8)],
)
def test_mathieu_at_characteristic_values_has_double_multiplier(kind, m, q):
    a = float(mathieu_a(m, q) if kind == "a" else mathieu_b(m, q))
    r = floquet(mathieu(a, q), PI, vectorized=True)
    sign = (-1.0) ** m  # ce_m, se_m have period pi (m even) or 2 pi (m odd)
    # well-conditioned invariants: trace(monodromy) = 2 sign, det = 1 (Liouville)
    assert abs(np.trace(r.monodromy) - 2 * sign) < 1e-9
    assert abs(np.sum(r.log_abs_multipliers)) < 1e-11
    # the double multiplier itself is a Jordan block: off by the sqrt of the monodromy error (not of
    # eps): Magnus-6 truncation (trace error <= 5e-13, deterministic) plus rounding (observed <= 1e-14,
    # worst case K n eps ||M|| = 3e-13) give |mu - sign| ~ sqrt(5e-13) = 7e-7 (m = 1, q = 0.4)
    assert np.all(np.abs(r.multipliers - sign) < 1e-6)
    assert np.all(np.abs(r.exponents.real) < 1e-6)
    assert not r.stable  # conservative, not asymptotically stable


def first_paul_trap_edge():
    """q* with b_1(q*) = 0: end of the first stability region on the line a = 0."""
    return brentq(lambda q: mathieu_b(1, q), 0.5, 1.5, xtol=1e-15, rtol=1e-15)


def test_first_stability_edge_on_a_zero_line():
    q_star = first_paul_trap_edge()
    assert abs(q_star - 0.908046) < 1e-6  # classic Paul-trap value

    def trace_plus_two(q):
        return np.trace(floquet(mathieu(0.0, q), PI, vectorized=True).monodromy) + 2.0

    # just inside: multipliers a complex pair on the unit circle (bounded motion)
    inside = floquet(mathieu(0.0, q_star * (1 - 1e-3)), PI, vectorized=True)
    assert abs(inside.max_abs_multiplier - 1.0) < 1e-10
    assert np.all(np.abs(inside.multipliers.imag) > 1e-3)
    assert trace_plus_two(q_star * (1 - 1e-3)) > 0
    # just outside: real multipliers below -1, exponential growth
    outside = floquet(mathieu(0.0, q_star * (1 + 1e-3)), PI, vectorized=True)
    assert outside.growth_rate_per_s > 1e-2
    assert np.all(outside.multipliers.imag == 0) and np.all(outside.multipliers.real < 0)
    assert outside.multipliers[0].real < -1.0
    assert trace_plus_two(q_star * (1 + 1e-3)) < 0
    # the edge located from our Floquet multipliers agrees with scipy's characteristic value
    q_edge = brentq(trace_plus_two, q_star * 0.99, q_star * 1.01, xtol=1e-14)
    assert abs(q_edge - q_star) < 1e-9 * q_star
    # and at the edge the multiplier is -1 (double). A Jordan block: a trace error d moves the
    # multipliers by ~sqrt(d), so use a finer grid than the default (~1e-11 trace error)
    edge = floquet(mathieu(0.0, q_star), PI, vectorized=True, n_intervals=400)
    assert abs(np.trace(edge.monodromy) + 2.0) < 1e-12
    assert np.all(np.abs(edge.multipliers + 1.0) < 1e-6)


@pytest.mark.parametrize(
    ("a", "q", "mu"),
    [(0.0, 0.5, 0.05), (0.0, 1.2, 0.5), (2.0, 0.3, 0.2), (-0.3, 0.4, 1.0)],
)
def test_damped_mathieu_exponents_shift_by_minus_mu(a, q, mu):
    """x = exp(-mu t) u maps the damped equation to u'' + (a - mu^2 - 2q cos 2t) u = 0."""
    damped = floquet(mathieu(a, q, mu), PI, vectorized=True)
    undamped = floquet(mathieu(a - mu * mu, q), PI, vectorized=True)
    assert np.allclose(damped.exponents.real, undamped.exponents.real - mu, rtol=0, atol=1e-10)
    assert np.allclose(damped.exponents.imag, undamped.exponents.imag, rtol=0, atol=1e-9)
    assert abs(np.sum(damped.exponents.real) + 2 * mu) < 1e-11  # trace A = -2 mu
    assert damped.stable == (undamped.growth_rate_per_s - mu < 0)


def test_damped_mathieu_at_characteristic_value_is_exact_minus_mu():
    q, mu = 1.0, 0.3
    a = float(mathieu_a(1, q)) + mu * mu  # u-equation sits exactly on a_1(q): multiplier -1
    r = floquet(mathieu(a, q, mu), PI, vectorized=True, n_intervals=400)  # Jordan block
    assert np.allclose(r.exponents.real, -mu, rtol=1e-6, atol=0)
    assert np.allclose(r.exponents.imag, 1.0, rtol=1e-6)  # arg(-1) / pi
    assert r.stable and abs(r.growth_rate_per_s + mu) < 1e-6 * mu


def test_heavily_damped_mathieu_underflowing_multipliers():
    """mu = 250: multipliers exp(-250 pi) ~ 1e-341 underflow; exponents still exact."""
    q, mu = 0.5, 250.0
    a = mu * mu  # u-equation: u'' - 2 q cos(2t) u = 0, inside the first stability region
    und = floquet(mathieu(0.0, q), PI, vectorized=True)
    assert np.allclose(und.exponents.real, 0.0, atol=1e-10)
    r = floquet(mathieu(a, q, mu), PI, n_intervals=800, substeps=8, vectorized=True)
    assert np.all(r.multipliers == 0)  # not representable
    assert np.allclose(r.exponents.real, -mu, rtol=1e-11, atol=0)
    assert np.allclose(r.log_abs_multipliers, -mu * PI, rtol=1e-11)
    assert r.stable
    assert np.allclose(np.abs(r.exponents.imag), np.abs(und.exponents.imag), atol=1e-8)


# --------------------------------------------------------------------------------------------
# frozen-time eigenvalues mislead


def test_markus_yamabe_frozen_stable_but_floquet_unstable():
    for t in np.linspace(0, PI, 7):
        ev = np.linalg.eigvals(markus_yamabe(t))
        assert np.allclose(ev.real, -0.25, atol=1e-12)
    r = floquet(markus_yamabe, PI)
    # x1 = e^{t/2} (-cos t, sin t), x2 = e^{-t} (sin t, cos t): multipliers -e^{pi/2}, -e^{-pi}
    assert np.allclose(r.exponents.real, [0.5, -1.0], rtol=1e-10, atol=0)
    assert np.allclose(r.multipliers, [-math.exp(PI / 2), -math.exp(-PI)], rtol=1e-10, atol=0)
    assert np.allclose(r.exponents.imag, 1.0, rtol=1e-12)
    assert not r.stable
    assert abs(r.growth_rate_per_s - 0.5) < 1e-10
    assert abs(r.max_abs_multiplier - math.exp(PI / 2)) < 1e-9


def test_vinograd_frozen_eigenvalues_constant_but_unstable():
    for t in np.linspace(0, PI / 6, 5):
        assert np.allclose(np.sort(np.linalg.eigvals(vinograd(t)).real), [-10.0, -1.0])
    r = floquet(vinograd, PI / 6)
    # x = e^{2t}(cos 6t + 2 sin 6t, 2 cos 6t - sin 6t), e^{-13t}(...): exponents 2 and -13
    assert np.allclose(r.exponents.real, [2.0, -13.0], rtol=1e-10, atol=0)
    assert np.allclose(r.multipliers, [-math.exp(PI / 3), -math.exp(-13 * PI / 6)], rtol=1e-9)
    assert not r.stable


# --------------------------------------------------------------------------------------------
# hard conditioning


def test_stiff_rotating_frame_periodic_schur_beats_direct():
    D = np.array([1.0, -1e3, -2e3])
    A = rotating_frame(D, 1.0)
    kw = dict(n_intervals=500, substeps=40, vectorized=True)
    r = floquet(A, 1.0, **kw)
    assert np.allclose(r.exponents.real, D, rtol=1e-8, atol=0)
    assert np.allclose(r.exponents.imag, 0.0, atol=1e-9)
    assert r.multipliers[1] == 0 and r.multipliers[2] == 0  # exp(-1000) underflows
    assert isinstance(r.schur, PeriodicSchur) and r.schur.K == 500
    d = floquet(A, 1.0, method="direct", **kw)
    assert abs(d.exponents.real[0] - 1.0) < 1e-9  # the dominant one is fine ...
    rel = np.abs(np.sort(d.exponents.real)[:2] - np.array([-2e3, -1e3])) / np.array([2e3, 1e3])
    assert np.all(rel > 0.5)  # ... the damped ones are lost in the rounding of the product
    # the same discretization with a stable dominant mode
    Ds = np.array([-0.5, -1e3, -2e3])
    rs = floquet(rotating_frame(Ds, 1.0), 1.0, **kw)
    assert rs.stable and np.allclose(rs.exponents.real, Ds, rtol=1e-8, atol=0)


def test_long_period_underflow_with_default_discretisation():
    D = np.array([0.5, -3.0, -6.0])
    T = 200.0  # exp(-1200) is far below the smallest double
    r = floquet(rotating_frame(D, T), T, vectorized=True)
    assert np.allclose(r.exponents.real, D, rtol=1e-9, atol=0)
    assert np.allclose(r.log_abs_multipliers, D * T, rtol=1e-9)
    assert r.multipliers[2] == 0 and not r.schur.representable.all()
    d = floquet(rotating_frame(D, T), T, method="direct", vectorized=True)
    assert np.abs(np.sort(d.exponents.real)[0] + 6.0) > 1.0


# --------------------------------------------------------------------------------------------
# interfaces


def test_casadi_function_and_vectorised_and_loop_agree():
    a, q = 0.2, 0.6
    t = casadi.SX.sym("t")
    Acs = casadi.Function(
        "A",
        [t],
        [casadi.vertcat(casadi.horzcat(0, 1), casadi.horzcat(-(a - 2 * q * casadi.cos(2 * t)), 0))],
    )
    r_cs = floquet(Acs, PI, n_intervals=100)
    r_vec = floquet(mathieu(a, q), PI, n_intervals=100, vectorized=True)
    r_loop = floquet(lambda s: mathieu(a, q)(s), PI, n_intervals=100)
    assert np.allclose(r_cs.factors, r_vec.factors, rtol=0, atol=1e-14)
    assert np.allclose(r_loop.factors, r_vec.factors, rtol=0, atol=1e-14)
    assert np.allclose(r_cs.multipliers, r_vec.multipliers, atol=1e-13)
    bad = casadi.Function("B", [t, casadi.SX.sym("u")], [t])
    with pytest.raises(ConfigError):
        floquet(bad, PI)
    nonsquare = casadi.Function("C", [t], [casadi.vertcat(t, t)])
    with pytest.raises(ConfigError):
        floquet(nonsquare, PI)


def test_constant_system_matches_lti_multipliers():
    rng = np.random.default_rng(0)
    A0 = rng.standard_normal((4, 4))
    T = 0.7
    r = floquet(lambda t: A0, T)
    ref = lti_multipliers(A0, T)
    assert np.allclose(r.multipliers, ref, rtol=1e-12, atol=0)
    assert np.all(np.diff(np.abs(ref)) <= 0)
    ev = np.linalg.eigvals(A0)
    assert abs(r.growth_rate_per_s - ev.real.max()) < 1e-12
    assert np.allclose(np.sort(r.exponents.real), np.sort(ev.real), atol=1e-12)


def test_result_fields_are_consistent():
    r = floquet(mathieu(0.0, 1.2, 0.1), PI, vectorized=True, t0_s=0.3)
    assert isinstance(r, FloquetResult)
    with pytest.raises(AttributeError):
        r.stable = True  # type: ignore[misc]
    K = r.factors.shape[0]
    assert r.times_s.shape == (K + 1,) and r.times_s[0] == 0.3 and r.times_s[-1] == 0.3 + PI
    M = np.eye(2)
    for f in r.factors:
        M = f @ M
    assert np.allclose(M, r.monodromy, rtol=1e-14, atol=0)
    assert np.all(np.diff(r.log_abs_multipliers) <= 0)
    assert np.allclose(r.multipliers, np.exp(r.exponents * PI), rtol=1e-12)
    assert np.isclose(r.max_abs_multiplier, math.exp(r.growth_rate_per_s * PI), rtol=1e-13)
    assert r.growth_rate_per_s == r.exponents.real.max()
    assert r.method == "periodic_schur" and r.period_s == PI
    assert np.isclose(r.stability_tol_per_s, 1e-8 / PI)
    # multipliers do not depend on the start time (similar monodromies)
    r0 = floquet(mathieu(0.0, 1.2, 0.1), PI, vectorized=True)
    assert np.allclose(r.multipliers, r0.multipliers, rtol=1e-10)
    # explicit tolerance
    r1 = floquet(mathieu(0.0, 0.5, 1e-9), PI, vectorized=True, stability_tol_per_s=1e-12)
    assert r1.stable and not floquet(mathieu(0.0, 0.5, 1e-9), PI, vectorized=True).stable


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(period_s=0.0),
        dict(period_s=-1.0),
        dict(period_s=float("nan")),
        dict(period_s=float("inf")),
        dict(period_s="pi"),
        dict(method="qr"),
        dict(integrator="rk4"),
        dict(n_intervals=0),
        dict(n_intervals=2.5),
        dict(substeps=0),
        dict(t0_s=float("nan")),
        dict(stability_tol_per_s=-1.0),
    ],
)
def test_bad_arguments_raise_config_error(kwargs):
    args = dict(period_s=PI)
    args.update(kwargs)
    with pytest.raises(ConfigError):
        floquet(markus_yamabe, **args)


def test_bad_system_matrices_raise_config_error():
    with pytest.raises(ConfigError):
        floquet(lambda t: np.zeros((2, 3)), 1.0)
    with pytest.raises(ConfigError):
        floquet(lambda t: np.full((2, 2), np.nan), 1.0)
    with pytest.raises(ConfigError):
        floquet(np.eye(2), 1.0)  # not callable
    with pytest.raises(ConfigError):
        floquet(lambda t: np.eye(2) * 1e9, 1.0)  # would need > 2e6 automatic steps
    with pytest.raises(ConfigError):
        lti_multipliers(np.zeros((2, 3)), 1.0)
    with pytest.raises(ConfigError):
        lti_multipliers(np.eye(2), 0.0)
    assert issubclass(ConfigError, ValueError)


def test_automatic_grouping_and_chunking_keep_results(monkeypatch):
    import saddlectl.stability.floquet_analysis as fq

    A = mathieu(0.0, 1.2, 0.1)
    ref = floquet(A, PI, vectorized=True)
    monkeypatch.setattr(fq, "_MAX_AUTO_FACTORS", 50)
    monkeypatch.setattr(fq, "_CHUNK_STEPS", 7)
    r = floquet(A, PI, vectorized=True)
    assert r.factors.shape[0] <= 50 < ref.factors.shape[0]
    assert np.allclose(r.exponents, ref.exponents, rtol=1e-10, atol=1e-12)
    r2 = floquet(A, PI, vectorized=True, n_intervals=13, substeps=11)
    assert r2.factors.shape[0] == 13
    assert np.allclose(r2.exponents.real, ref.exponents.real, atol=1e-9)


# --------------------------------------------------------------------------------------------
# package interface, scale invariance, batches


def test_package_exports_the_function():
    import saddlectl.stability as stability

    assert floquet_from_package is floquet and callable(floquet_from_package)
    assert {"floquet", "floquet_batch", "FloquetResult", "lti_multipliers",
            "transition_factors"} <= set(stability.__all__)
    assert stability.lab_frame_system.__module__ == "saddlectl.stability.lab_frame"


def scaled_mathieu(a, q, mu, c):
    """The Mathieu system in the state y = (x, c x'): A_y = S^-1 A S with x = S y, S = diag(1, 1/c)."""
    base = mathieu(a, q, mu)
    factor = np.array([[1.0, 1.0 / c], [c, 1.0]])

    def A(t):
        return base(t) * factor

    return A, factor


def test_step_rule_is_invariant_under_state_scaling():
    """The velocity in units of 1e-6: ||A|| ~ 1e6, but the multipliers (similarity-invariant) and
    the balanced step rule do not change. Without balancing the rule asks for ~1e8 steps."""
    ref = floquet(mathieu(0.3, 1.1, 0.05), PI, vectorized=True)
    A, factor = scaled_mathieu(0.3, 1.1, 0.05, 1e6)
    with pytest.raises(ConfigError, match="Magnus steps; pass n_intervals"):
        floquet(A, PI, vectorized=True, balance=False)
    r = floquet(A, PI, vectorized=True)
    # D = diag(d0, d1), d1 / d0 = 2^20 ~ 1e6: D^-1 A_y D is the unscaled matrix within 5 %
    assert r.balancing[1] / r.balancing[0] == pytest.approx(1e6, rel=0.05)
    assert r.factors.shape[0] == pytest.approx(ref.factors.shape[0], rel=0.1)
    # two well separated real multipliers (-4.15, -0.176; product exp(-0.1 pi)): accuracy 1e-10
    assert np.allclose(r.multipliers, ref.multipliers, rtol=1e-10, atol=0)
    # the factors are returned in the coordinates of A: their product is the monodromy of A_y
    assert np.allclose(r.monodromy, ref.monodromy * factor, rtol=1e-9)


def _family():
    """Damped Mathieu systems time-scaled by s: A_s(t) = s A(s t), period pi / s."""
    params = [(0.0, 0.5, 0.05, 1.0), (0.0, 1.2, 0.5, 2.0), (2.0, 0.3, 0.2, 0.5), (-0.3, 0.4, 1.0, 3.0)]
    singles = [(lambda t, a=a, q=q, mu=mu, s=sc: s * mathieu(a, q, mu)(s * np.asarray(t)))
               for a, q, mu, sc in params]

    def A(ts):  # (B, m) -> (B, m, 2, 2)
        return np.stack([f(t) for f, t in zip(singles, ts, strict=True)])

    periods = np.array([PI / p[3] for p in params])
    return A, singles, periods


@pytest.mark.parametrize("method", ["direct", "periodic_schur"])
def test_floquet_batch_equals_floquet_system_by_system(method):
    A, singles, periods = _family()
    batch = floquet_batch(A, periods, n_intervals=120, method=method)
    assert isinstance(batch, FloquetBatchResult) and batch.multipliers.shape == (4, 2)
    assert batch.n_intervals == 120 and batch.method == method
    for b, (f, T) in enumerate(zip(singles, periods, strict=True)):
        single = floquet(f, T, n_intervals=120, vectorized=True, method=method)
        assert batch.status[b] is FloquetStatus.OK
        np.testing.assert_allclose(batch.multipliers[b], single.multipliers, rtol=1e-12, atol=0)
        np.testing.assert_allclose(batch.exponents[b], single.exponents, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(batch.monodromy[b], single.monodromy, rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(batch.balancing[b], single.balancing)
        assert batch.growth_rate_per_s[b] == pytest.approx(single.growth_rate_per_s, rel=1e-12)
        assert batch.stable[b] == single.stable
        assert batch.stability_tol_per_s[b] == pytest.approx(single.stability_tol_per_s)


def test_floquet_batch_default_discretisation_and_failing_system():
    A, singles, periods = _family()

    def with_a_bad_system(ts):
        out = A(ts)
        out[2] = np.nan  # system 2 is broken: it gets a status, the others are computed
        return out

    batch = floquet_batch(with_a_bad_system, periods)
    assert [s.value for s in batch.status] == ["ok", "ok", "nonfinite", "ok"]
    assert np.all(np.isnan(batch.multipliers[2])) and not batch.stable[2]
    for b in (0, 1, 3):
        single = floquet(singles[b], periods[b], vectorized=True, n_intervals=batch.n_intervals,
                         substeps=batch.substeps)
        np.testing.assert_allclose(batch.multipliers[b], single.multipliers, rtol=1e-12, atol=0)
        # the common step rule is the finest of the batch: at least as fine as each system's own
        assert batch.n_intervals * batch.substeps >= floquet(singles[b], periods[b],
                                                             vectorized=True).factors.shape[0]


def test_floquet_batch_bad_arguments():
    A, _, periods = _family()
    with pytest.raises(ConfigError, match="finite periods > 0"):
        floquet_batch(A, [1.0, -1.0])
    with pytest.raises(ConfigError, match=r"shape \(B, m, n, n\)"):
        floquet_batch(lambda ts: np.zeros((ts.shape[1], 2, 2)), periods)
    with pytest.raises(ConfigError, match="method must be one of"):
        floquet_batch(A, periods, method="qr")
    with pytest.raises(ConfigError, match="callable"):
        floquet_batch(np.eye(2), periods)
