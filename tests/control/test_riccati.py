"""Tests of the periodic Riccati solvers (:mod:`saddlectl.control.riccati`).

Reference problems
------------------
* CAREX / DAREX (Abels & Benner, SLICOT Working Notes 1999-14 and 1999-16): the matrices below are
  written from the definitions in those collections (no data files). Examples whose number we are
  sure of are labelled with it; "-style" marks a problem built the same way whose number we do not
  vouch for. Where a closed form exists it is the reference; otherwise a 50-digit mpmath Newton
  (Kleinman / Hewer) iteration started from scipy's solution.
* Johansson, Kågström, Shiriaev & Varga (2007), periodic CARE obtained from an LTI problem by the
  periodic Lyapunov transformation ``z = P(t) x`` (as in Varga's PeriodicMatrixEquations.jl test
  suite): exact solution ``P(t) X_lti P(t)'``.
* Pittelkau (1993) magnetically actuated spacecraft (period 6074 s, r = 1e-11; Varga's test set):
  reference by backward integration of the Riccati ODE over four periods (DOP853, rtol 1e-13),
  which agreed with itself over one period to 2e-15 (values embedded below).
* Hench & Laub (IEEE TAC 39, 1994), Example 2, a 3-periodic DARE: 30-digit mpmath Newton solution of
  its cyclic lifted DARE (embedded below).
* Constructed periodic problems with known X(t): pick X(t) > 0, A(t), B(t), R; define Q(t) from the
  equation (Q psd checked).
"""

from __future__ import annotations

import math
import time

import mpmath as mp
import numpy as np
import pytest
import scipy.linalg as sla

from saddlectl.control.riccati import periodic_care, periodic_dare
from saddlectl.errors import ConfigError, SolverError


def rel(a, b):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b))


# ------------------------------------------------------------------------------------------------
# high-precision references
# ------------------------------------------------------------------------------------------------


def _mpm(a):
    return mp.matrix([[mp.mpf(float(x)) for x in row] for row in np.atleast_2d(a)])


def _tonp(M):
    return np.array([[float(M[i, j]) for j in range(M.cols)] for i in range(M.rows)])


def _vec_to_mat(v, n):
    X = mp.matrix(n, n)
    for j in range(n):
        for i in range(n):
            X[i, j] = v[i + n * j]
    return (X + X.T) / 2


def mp_care(A, B, Q, R, X0, dps=50):
    """Newton–Kleinman for the CARE in mpmath, started from a stabilising ``X0``."""
    with mp.workdps(dps):
        A, B, Q, R, X = map(_mpm, (A, B, Q, R, X0))
        n = A.rows
        for _ in range(60):
            K = R**-1 * B.T * X
            Ac = A - B * K
            rhs = -(Q + K.T * R * K)
            M = mp.zeros(n * n, n * n)
            for i in range(n):
                for j in range(n):
                    for k in range(n):
                        M[i + n * j, i + n * k] += Ac[k, j]
                        M[i + n * j, k + n * j] += Ac[k, i]
            v = mp.lu_solve(M, mp.matrix([rhs[i, j] for j in range(n) for i in range(n)]))
            Xn = _vec_to_mat(v, n)
            done = mp.mnorm(Xn - X, 1) <= mp.mpf(10) ** (-dps + 5) * mp.mnorm(Xn, 1)
            X = Xn
            if done:
                break
        return _tonp(X)


def mp_dare(A, B, Q, R, X0, dps=50):
    """Newton–Hewer for the DARE in mpmath, started from a stabilising ``X0``."""
    with mp.workdps(dps):
        A, B, Q, R, X = map(_mpm, (A, B, Q, R, X0))
        n = A.rows
        for _ in range(80):
            K = (R + B.T * X * B) ** -1 * (B.T * X * A)
            Ac = A - B * K
            rhs = Q + K.T * R * K
            M = mp.eye(n * n)
            for i in range(n):
                for j in range(n):
                    for k in range(n):
                        for l in range(n):
                            M[i + n * j, k + n * l] -= Ac[k, i] * Ac[l, j]
            v = mp.lu_solve(M, mp.matrix([rhs[i, j] for j in range(n) for i in range(n)]))
            Xn = _vec_to_mat(v, n)
            done = mp.mnorm(Xn - X, 1) <= mp.mpf(10) ** (-dps + 5) * mp.mnorm(Xn, 1)
            X = Xn
            if done:
                break
        return _tonp(X)


# ------------------------------------------------------------------------------------------------
# constant coefficients: the periodic solvers must reproduce the algebraic Riccati equations
# ------------------------------------------------------------------------------------------------


def _carex(name):
    """(A, B, Q, R, X_reference) of a CAREX(-style) example."""
    if name == "1.1":  # Laub 1979, Ex. 1: exact X = [[2, 1], [1, 2]]
        return (np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]),
                np.diag([1.0, 2.0]), np.eye(1), np.array([[2.0, 1.0], [1.0, 2.0]]))
    if name == "1.2":  # Laub 1979, Ex. 2: exact X = (1 + sqrt 2) [[9, 6], [6, 4]]
        Q = np.array([[9.0, 6.0], [6.0, 4.0]])
        return (np.array([[4.0, 3.0], [-4.5, -3.5]]), np.array([[1.0], [-1.0]]), Q, np.eye(1),
                (1.0 + math.sqrt(2.0)) * Q)
    kind, eps = name.split("@")
    eps = float(eps)
    if kind == "2.1":  # Arnold & Laub: A = diag(1, -2), B = [eps, 0]', closed form, |X| ~ 2/eps^2
        x11 = (1.0 + math.sqrt(1.0 + eps**2)) / eps**2
        x12 = 1.0 / (1.0 + eps**2 * x11)
        x22 = (1.0 - eps**2 * x12**2) / 4.0
        return (np.diag([1.0, -2.0]), np.array([[eps], [0.0]]), np.ones((2, 2)), np.eye(1),
                np.array([[x11, x12], [x12, x22]]))
    if kind == "2.4":  # R = [[1 + eps, 1], [1, 1]] nearly singular: mpmath reference
        A = np.array([[-0.1, 0.0], [0.0, -0.02]])
        B = np.array([[0.1, 0.0], [0.001, 0.01]])
        R = np.array([[1.0 + eps, 1.0], [1.0, 1.0]])
        Q = np.array([[100.0, 1000.0], [1000.0, 10000.0]])
        return A, B, Q, R, mp_care(A, B, Q, R, sla.solve_continuous_are(A, B, Q, R))
    if kind == "2.5":  # closed-loop poles -eps +- i (near the imaginary axis); exact X
        A = np.array([[3.0 - eps, 1.0], [4.0, 2.0 - eps]])
        Q = np.array([[4 * eps - 11, 2 * eps - 5], [2 * eps - 5, 2 * eps - 2]])
        return A, np.array([[1.0], [1.0]]), Q, np.eye(1), np.array([[2.0, 1.0], [1.0, 1.0]])
    if kind == "cheap":  # CAREX-style: double integrator, Q = I, R = eps (cheap control)
        x2 = math.sqrt(eps)
        x3 = math.sqrt(eps * (1.0 + 2.0 * x2))
        return (np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), np.eye(2),
                np.array([[eps]]), np.array([[x2 * x3 / eps, x2], [x2, x3]]))
    raise KeyError(name)


# measured relative errors of periodic_care (period 1 s) are all <= 2e-9 (CAREX 2.5 @ 1e-6,
# whose X is intrinsically ill-conditioned) and mostly ~1e-15; the tolerances leave a margin.
CAREX_CASES = [
    ("1.1", 1e-12),
    ("1.2", 1e-12),
    ("2.1@1e-2", 1e-12),
    ("2.1@1e-6", 1e-12),
    ("2.4@1e-2", 1e-11),
    ("2.4@1e-6", 1e-8),
    ("2.5@1e-2", 1e-11),
    ("2.5@1e-6", 3e-8),
    ("cheap@1e-6", 1e-11),
]


@pytest.mark.parametrize(("name", "tol"), CAREX_CASES)
def test_constant_coefficients_reduce_to_care(name, tol):
    A, B, Q, R, Xref = _carex(name)
    sol = periodic_care(A, B, Q, R, 1.0)
    for t in (0.0, 0.37, -2.9):
        assert rel(sol.X(t), Xref) < tol
    assert max(rel(x, Xref) for x in sol.X_grid) < tol
    Kref = np.linalg.solve(R, B.T @ Xref)
    assert rel(sol.K(0.61), Kref) < 10 * tol
    # closed-loop multipliers are the eigenvalues of expm(T (A - B K)). Their sum and product (the
    # characteristic polynomial) are well conditioned functions of the matrix; the eigenvalues
    # themselves are not where they are (nearly) defective (the Jordan block of CAREX 1.1, whose
    # computed eigenvalues are fixed only to ~sqrt(eps) and vary with the LAPACK build). The
    # spectral radius is compared with the bound that follows from the polynomial's perturbation.
    Mref = sla.expm(A - B @ Kref)
    mu = sol.closed_loop_multipliers
    mtol = 1e-9 + 10 * tol
    delta = mtol * np.linalg.norm(Mref)  # backward error of the multiplier matrix
    assert abs(np.sum(mu) - np.trace(Mref)) < 2 * delta
    assert abs(np.prod(mu) - np.linalg.det(Mref)) < 2 * np.linalg.norm(Mref) * delta + delta**2
    rho = np.max(np.abs(np.linalg.eigvals(Mref)))
    assert abs(np.max(np.abs(mu)) - rho) < _root_perturbation_2x2(Mref, delta)
    assert np.all(np.abs(mu) < 1.0)


def _root_perturbation_2x2(M, delta):
    """Bound on how far the eigenvalues of a 2x2 ``M`` move under a perturbation of norm ``delta``.

    The eigenvalues are ``t/2 +- sqrt(t^2/4 - d)`` (trace ``t``, determinant ``d``). A perturbation
    ``E`` with ``||E|| <= delta`` changes ``t`` by at most ``2 delta`` and ``d`` by at most
    ``2 ||M|| delta + delta^2``; the square root of the discriminant ``s`` moves by at most
    ``min(|ds| / sqrt|s|, sqrt|ds|)``: linearly for separated eigenvalues, as ``sqrt(delta)`` for a
    (nearly) defective pair.
    """
    t, d = np.trace(M), np.linalg.det(M)
    dt, dd = 2 * delta, 2 * np.linalg.norm(M) * delta + delta**2
    disc = t * t / 4 - d
    ddisc = abs(t) / 2 * dt + dt * dt / 4 + dd
    droot = math.sqrt(ddisc) if disc == 0 else min(ddisc / math.sqrt(abs(disc)), math.sqrt(ddisc))
    return dt / 2 + droot


def test_badly_scaled_care_beats_or_matches_scipy():
    """CAREX 2.1 with eps = 1e-6: |X| ~ 2e12; scipy loses ~4 digits, the periodic solver none."""
    A, B, Q, R, Xref = _carex("2.1@1e-6")
    err_scipy = rel(sla.solve_continuous_are(A, B, Q, R), Xref)
    err_ours = rel(periodic_care(A, B, Q, R, 1.0).X(0.0), Xref)
    assert err_ours < 1e-13  # measured 1e-15
    assert err_ours < err_scipy  # scipy measured 1.8e-12


def _darex(name):
    if name == "1.1":  # exact X = (1 + sqrt 5)/2 [[9, 6], [6, 4]]
        Q = np.array([[9.0, 6.0], [6.0, 4.0]])
        return (np.array([[4.0, 3.0], [-4.5, -3.5]]), np.array([[1.0], [-1.0]]), Q, np.eye(1),
                0.5 * (1.0 + math.sqrt(5.0)) * Q)
    if name == "1.3":  # singular R = 0, exact X = I
        return (np.array([[2.0, -1.0], [1.0, 0.0]]), np.array([[1.0], [0.0]]),
                np.array([[0.0, 0.0], [0.0, 1.0]]), np.zeros((1, 1)), np.eye(2))
    if name == "1.2":  # as recalled from DAREX; reference mpmath, so provenance is immaterial
        A = np.array([[0.9512, 0.0], [0.0, 0.9048]])
        B = np.array([[4.877, 4.877], [-1.1895, 3.569]])
        R = np.array([[1.0 / 3.0, 0.0], [0.0, 3.0]])
        Q = np.array([[0.005, 0.0], [0.0, 0.02]])
        return A, B, Q, R, mp_dare(A, B, Q, R, sla.solve_discrete_are(A, B, Q, R))
    kind, eps = name.split("@")
    eps = float(eps)
    if kind == "d2.1":  # DAREX-style discrete analogue of CAREX 2.1, closed form, |X| ~ 3/eps^2
        a1, a2 = 2.0, 0.5
        c2, c1 = eps**2, 1.0 - a1**2 - eps**2
        x11 = (-c1 + math.sqrt(c1**2 + 4.0 * c2)) / (2.0 * c2)
        x12 = 1.0 / (1.0 - a1 * a2 / (1.0 + eps**2 * x11))
        x22 = (1.0 - eps**2 * a2**2 * x12**2 / (1.0 + eps**2 * x11)) / (1.0 - a2**2)
        return (np.diag([a1, a2]), np.array([[eps], [0.0]]), np.ones((2, 2)), np.eye(1),
                np.array([[x11, x12], [x12, x22]]))
    raise KeyError(name)


@pytest.mark.parametrize(
    ("name", "tol"),
    [("1.1", 1e-13), ("1.2", 1e-12), ("1.3", 1e-13), ("d2.1@1e-2", 1e-13), ("d2.1@1e-6", 1e-11),
     ("d2.1@1e-8", 1e-9)],
)
def test_constant_sequences_reduce_to_dare(name, tol):
    A, B, Q, R, Xref = _darex(name)
    sol = periodic_dare([A] * 3, [B] * 3, [Q] * 3, [R] * 3)
    assert max(rel(x, Xref) for x in sol.X_grid) < tol
    assert sol.residual < max(tol, 1e-12)
    assert np.all(np.abs(sol.closed_loop_multipliers) < 1.0)
    single = periodic_dare(A, B, Q, R)  # a 2-D array is constant, N = 1
    assert single.N == 1 and rel(single.X(0), Xref) < tol


def test_badly_scaled_dare_beats_scipy():
    A, B, Q, R, Xref = _darex("d2.1@1e-8")
    err_scipy = rel(sla.solve_discrete_are(A, B, Q, R), Xref)  # measured 2e-8
    err_ours = rel(periodic_dare(A, B, Q, R).X(0), Xref)  # measured 1.4e-11
    assert err_ours < 1e-9 < err_scipy


# ------------------------------------------------------------------------------------------------
# periodic continuous-time problems with exact solutions
# ------------------------------------------------------------------------------------------------


def test_scalar_periodic_care_exact():
    """X(t) = 2 + sin t, a(t) = 0.2 cos t + 0.1, b = 1, r = 1, q from the equation."""
    T = 2.0 * math.pi

    def Xex(t):
        return 2.0 + math.sin(t)

    def a(t):
        return 0.2 * math.cos(t) + 0.1

    def q(t):
        return -math.cos(t) - 2.0 * a(t) * Xex(t) + Xex(t) ** 2

    assert min(q(t) for t in np.linspace(0.0, T, 400)) > 0.1
    sol = periodic_care(lambda t: [[a(t)]], np.eye(1), lambda t: [[q(t)]], np.eye(1), T)
    ts = np.random.default_rng(0).uniform(-T, 3 * T, 12)
    err = max(abs(sol.X(t)[0, 0] - Xex(t)) / Xex(t) for t in ts)
    assert err < 1e-10  # measured ~1e-13
    assert sol.residual < 1e-9 and sol.node_defect < 1e-11
    assert sol.X(ts).shape == (12, 1, 1)
    # closed loop a - X: multiplier exp(int_0^T (a - X) dt) = exp((0.1 - 2) T)
    assert abs(sol.closed_loop_multipliers[0] - math.exp(-1.9 * T)) < 1e-9 * math.exp(-1.9 * T)


def test_switched_scalar_periodic_care_exact_by_moebius_composition():
    """Piecewise-constant coefficients switching at T/2 (a node); the exact solution is the fixed
    point of the composition of the two constant-coefficient Möbius maps (50-digit mpmath)."""
    T = 3.0
    c1 = (1.5, 2.0, 1.0)  # (a, s = b^2/r, q) on [0, T/2)
    c2 = (-0.5, 0.2, 4.0)  # on [T/2, T)

    def piece(t):
        return c1 if (t % T) < T / 2 else c2

    sol = periodic_care(
        lambda t: [[piece(t)[0]]], lambda t: [[math.sqrt(piece(t)[1])]],
        lambda t: [[piece(t)[2]]], np.eye(1), T, n_intervals=16,
    )
    with mp.workdps(50):
        def ham(c, tau):
            a_, s_, q_ = (mp.mpf(x) for x in c)
            return mp.expm(mp.matrix([[a_, -s_], [-q_, -a_]]) * tau)

        half = mp.mpf(T) / 2
        Pi = ham(c2, half) * ham(c1, half)  # monodromy at t = 0
        ev, V = mp.eig(Pi)
        i = min(range(2), key=lambda j: abs(ev[j]))
        X0 = V[1, i] / V[0, i]

        def x_exact(t):  # backward Möbius from the next switching time
            t = mp.mpf(t) % T
            if t < half:
                Xh = ham(c2, -half) * mp.matrix([[1], [X0]])  # X(T/2) from X(T) = X0
                U = ham(c1, t - half) * mp.matrix([[1], [Xh[1] / Xh[0]]])
            else:
                U = ham(c2, t - T) * mp.matrix([[1], [X0]])
            return float(U[1] / U[0])

        for t in (0.0, 0.4, 1.2, 1.5, 1.9, 2.99, 7.7):
            assert abs(sol.X(t)[0, 0] - x_exact(t)) < 1e-12 * abs(x_exact(t))  # measured 4e-15


def _rot(w, t):
    c, s = math.cos(w * t), math.sin(w * t)
    return np.array([[c, s], [-s, c]]), w * np.array([[-s, c], [-c, -s]])


def _johansson():
    """Johansson et al. 2007 example: LTI (A, B, Q, R) turned periodic by z = P(t) x."""
    A = np.array([[1.0, 0.5], [3.0, 5.0]])
    B = np.array([[3.0], [1.0]])
    w, T = 2.0, math.pi

    def Ap(t):
        P, Pd = _rot(w, t)
        return Pd @ P.T + P @ A @ P.T

    def Bp(t):
        return _rot(w, t)[0] @ B

    return A, B, Ap, Bp, w, T


@pytest.mark.parametrize("method", ["auto", "collapse-propagate"])
def test_johansson_periodic_care_exact(method):
    A, B, Ap, Bp, w, T = _johansson()
    Q, R = np.eye(2), np.eye(1)
    Xlti = mp_care(A, B, Q, R, sla.solve_continuous_are(A, B, Q, R))

    def Xex(t):
        P = _rot(w, t)[0]
        return P @ Xlti @ P.T

    sol = periodic_care(Ap, Bp, Q, R, T, method=method)
    assert sol.method == ("collapse" if method == "auto" else method)
    ts = np.random.default_rng(1).uniform(-T, 2 * T, 8)
    assert max(rel(sol.X(t), Xex(t)) for t in ts) < 1e-10  # measured 4.5e-12
    assert max(rel(sol.X_grid[k], Xex(sol.t_grid[k])) for k in range(sol.n_intervals)) < 1e-10
    K = sol.K(ts[0])
    assert rel(K, Bp(ts[0]).T @ Xex(ts[0])) < 1e-10
    # P(T) = I, so the closed-loop monodromy is similar to expm(T (A - B K_lti))
    mu_ref = np.sort_complex(np.exp(T * np.linalg.eigvals(A - B @ B.T @ Xlti)))
    mu = np.sort_complex(sol.closed_loop_multipliers)
    assert np.max(np.abs(mu - mu_ref) / np.abs(mu_ref)) < 1e-8
    assert rel(sol.X(0.3 + 5 * T), sol.X(0.3)) < 1e-13  # periodic


def test_johansson_multipliers_against_floquet_helper():
    pytest.importorskip("saddlectl.stability.floquet_analysis")
    _, _, Ap, Bp, _, T = _johansson()
    sol = periodic_care(Ap, Bp, np.eye(2), np.eye(1), T)
    # independent integration of A - B K(t) (K from the Möbius interpolant) by the Floquet
    # helper: measured 1.3e-6 relative with 32 x 4 Magnus-6 steps
    fr = sol.closed_loop_floquet(method="direct", n_intervals=32, substeps=4)
    mu = np.sort_complex(np.asarray(fr.multipliers, dtype=complex))
    assert np.max(np.abs(mu - np.sort_complex(sol.closed_loop_multipliers))
                  / np.abs(mu)) < 1e-4
    assert fr.stable


def _constructed(n, m, nscale, seed):
    """Periodic CARE with exact solution X(t) = X0 + X1 sin t + X2 cos 2t.

    A(t) = X^-1 (-(N + dX/dt)/2 + Om) with N(t) > 0 and Om(t) skew gives A'X + XA + dX/dt = -N,
    so Q = N + X B R^-1 B' X >= 0 satisfies the equation, and X is the stabilising solution
    (d/dt x'Xx = -x'(N + 2 X S X) x < 0 along the closed loop).
    """
    rng = np.random.default_rng(seed)
    M0 = rng.standard_normal((n, n))
    X0 = M0 @ M0.T + n * np.eye(n)
    X1 = 0.25 * (lambda G: G + G.T)(rng.standard_normal((n, n)))
    X2 = 0.15 * (lambda G: G + G.T)(rng.standard_normal((n, n)))
    Om0 = (lambda G: G - G.T)(rng.standard_normal((n, n)))
    N0 = (lambda G: G @ G.T + np.eye(n))(rng.standard_normal((n, n))) * nscale
    B0 = rng.standard_normal((n, m))
    B1 = 0.5 * rng.standard_normal((n, m))
    R = 0.7 * np.eye(m)
    Rinv = np.linalg.inv(R)

    def X(t):
        return X0 + X1 * math.sin(t) + X2 * math.cos(2 * t)

    def Xd(t):
        return X1 * math.cos(t) - 2 * X2 * math.sin(2 * t)

    def Nt(t):
        return N0 * (1.0 + 0.5 * math.sin(t + 1.0))

    def A(t):
        return np.linalg.solve(X(t), -(Nt(t) + Xd(t)) / 2 + Om0 * (1.0 + math.cos(t)))

    def B(t):
        return B0 + B1 * math.cos(t)

    def Q(t):
        Xt, Bt = X(t), B(t)
        q = Nt(t) + Xt @ Bt @ Rinv @ Bt.T @ Xt
        return (q + q.T) / 2

    return A, B, Q, R, X


@pytest.mark.parametrize(("n", "nscale", "tol"), [(3, 1.0, 1e-8), (2, 20.0, 1e-8)])
def test_constructed_matrix_periodic_care_exact(n, nscale, tol):
    """m = 1. With nscale = 20 the closed-loop multipliers reach ~1e-33 and the Hamiltonian
    monodromy has condition number > 1e60. rtol = 1e-10 to keep the test fast: measured errors
    1e-10 and 1.7e-10 (1.2e-11 and 5e-12 with rtol = 1e-11)."""
    A, B, Q, R, Xex = _constructed(n, 1, nscale, seed=0)
    T = 2 * math.pi
    assert min(np.linalg.eigvalsh(Q(t)).min() for t in np.linspace(0, T, 60)) > 0.0
    sol = periodic_care(A, B, Q, R, T, rtol=1e-10)
    ts = np.random.default_rng(2).uniform(0.0, T, 6)
    assert max(rel(sol.X(t), Xex(t)) for t in ts) < tol
    assert max(rel(sol.X_grid[k], Xex(sol.t_grid[k])) for k in range(sol.n_intervals)) < tol
    assert np.all(np.abs(sol.closed_loop_multipliers) < 1.0)
    if nscale > 1:
        hm = np.abs(sol.info["hamiltonian_multipliers"])
        assert hm[0] > 1e30  # the monodromy itself is hopelessly ill-conditioned


def test_periodic_lyapunov_as_riccati_without_inputs():
    """m = 0: -dX/dt = A'X + XA + N with the constructed X(t) (A'X + XA + dX/dt = -N)."""
    A, B, Q, R, Xex = _constructed(2, 1, 1.0, seed=3)

    def N(t):
        Xt, Bt = Xex(t), B(t)
        return Q(t) - Xt @ Bt @ np.linalg.solve(R, Bt.T) @ Xt

    sol = periodic_care(A, np.zeros((2, 0)), N, np.zeros((0, 0)), 2 * math.pi)
    assert max(rel(sol.X(t), Xex(t)) for t in (0.3, 2.0, 5.1)) < 1e-10  # measured 6e-13
    assert sol.K(0.2).shape == (0, 2)
    # discrete: periodic Stein equation X_k = Q_k + A_k' X_{k+1} A_k against the lifted one
    rng = np.random.default_rng(0)
    As = [0.5 * rng.standard_normal((3, 3)) for _ in range(3)]
    Qs = [np.eye(3) * (k + 1) for k in range(3)]
    d = periodic_dare(As, np.zeros((3, 0)), Qs, np.zeros((0, 0)))
    Al, _, Ql, _, off = _lift(As, [np.zeros((3, 0))] * 3, Qs, [np.zeros((0, 0))] * 3)
    Xl = sla.solve_discrete_lyapunov(Al.T, Ql)
    assert max(rel(d.X(k), Xl[off[k]:off[k + 1], off[k]:off[k + 1]]) for k in range(3)) < 1e-12


PITTELKAU_X0 = np.array([
    [120.81031705200223, -53.09756495410856, 32.517093110118005, -122.42994808719777],
    [-53.097564954108535, 458.9967273102061, 316.66876501854483, 66.74753000060103],
    [32.517093110118, 316.6687650185449, 345.29801930239745, -41.53421615502439],
    [-122.42994808719777, 66.74753000060106, -41.534216155024396, 303.79749031868624],
])
PITTELKAU_XT3 = np.array([
    [946.7351240229159, 288.96592489132956, 223.05122615637873, -1294.153381025241],
    [288.9659248913297, 177.1611910230323, 90.75335502565652, -353.5801007341911],
    [223.05122615637853, 90.7533550256563, 88.89366830457664, -274.6396373567987],
    [-1294.1533810252406, -353.58010073419103, -274.63963735679874, 1904.5893512282203],
])


def test_pittelkau_spacecraft_periodic_care():
    w = 0.00103448
    T = 2 * math.pi / w
    a = np.array([
        [0, 0, 5.318064566757217e-02, 0],
        [0, 0, 0, 5.318064566757217e-02],
        [-1.352134256362805e-03, 0, 0, -7.099273035392090e-02],
        [0, -7.557182037479544e-04, 3.781555288420663e-02, 0],
    ])

    def b(t):
        return np.array([[0.0], [0.0], [0.1389735e-6 * math.sin(w * t)],
                         [-0.3701336e-7 * math.cos(w * t)]])

    sol = periodic_care(a, b, np.diag([2.0, 1.0, 0.0, 0.0]), np.array([[1e-11]]), T, rtol=1e-10)
    assert rel(sol.X(0.0), PITTELKAU_X0) < 1e-9  # measured 4e-14 with the default rtol
    assert rel(sol.X(T / 3), PITTELKAU_XT3) < 1e-9
    assert sol.residual < 1e-8
    # open loop is marginally stable (eigenvalues on the imaginary axis); the closed loop is not
    assert np.max(np.abs(sol.closed_loop_multipliers)) < 1e-3


def test_rotating_saddle_lab_frame_lqr_and_filter():
    """The application: a particle in a saddle potential rotating at Omega, seen in the lab
    frame (period pi / Omega), one force direction; open loop unstable, closed loop stable,
    checked against an independent Floquet integration of A - B K(t)."""
    pytest.importorskip("saddlectl.stability.floquet_analysis")
    from saddlectl.stability import floquet

    w0, Om, gam = 2 * math.pi, 2 * math.pi * 0.3, 0.01
    T = math.pi / Om

    def A(t):
        c, s = math.cos(Om * t), math.sin(Om * t)
        Rm = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        M = np.zeros((6, 6))
        M[:3, 3:] = np.eye(3)
        M[3:, :3] = -Rm @ np.diag([w0**2, -(w0**2), (1.3 * w0) ** 2]) @ Rm.T
        M[3:, 3:] = -gam * np.eye(3)
        return M

    B = np.vstack([np.zeros((3, 1)), [[1.0], [0.3], [0.2]]])
    sol = periodic_care(A, B, np.eye(6), 0.1 * np.eye(1), T)
    assert sol.residual < 1e-10 and sol.node_defect < 1e-12  # measured 4.5e-12, 1e-14
    assert floquet(A, T, method="direct", n_intervals=64, substeps=4).max_abs_multiplier > 1.0
    mu = np.abs(sol.closed_loop_multipliers)
    fr = sol.closed_loop_floquet(method="direct", n_intervals=32, substeps=4)
    assert fr.stable and abs(fr.max_abs_multiplier - mu[0]) < 1e-6 * mu[0]
    filt = periodic_care(A, np.hstack([np.eye(3), np.zeros((3, 3))]), 0.01 * np.eye(6),
                         1e-3 * np.eye(3), T, kind="filter")
    assert filt.residual < 1e-10
    ff = filt.closed_loop_floquet(method="direct", n_intervals=32, substeps=4)
    assert abs(ff.max_abs_multiplier - abs(filt.closed_loop_multipliers[0])) < 1e-6


# ------------------------------------------------------------------------------------------------
# filter form and duality (continuous time)
# ------------------------------------------------------------------------------------------------


def test_johansson_periodic_filter_exact():
    """Filter variant: x' = A_p x + w, y = C_p x + v with A_p, C_p = C P(t)', W_p = P W P'."""
    A = np.array([[1.0, 0.5], [3.0, 5.0]])
    C = np.array([[3.0, 1.0]])
    w, T = 2.0, math.pi
    Plti = mp_care(A.T, C.T, np.eye(2), np.eye(1),
                   sla.solve_continuous_are(A.T, C.T, np.eye(2), np.eye(1)))

    def Ap(t):
        P, Pd = _rot(w, t)
        return Pd @ P.T + P @ A @ P.T

    def Cp(t):
        return C @ _rot(w, t)[0].T

    def Pex(t):
        P = _rot(w, t)[0]
        return P @ Plti @ P.T

    sol = periodic_care(Ap, Cp, np.eye(2), np.eye(1), T, kind="filter")
    ts = np.random.default_rng(3).uniform(-T, 2 * T, 6)
    assert max(rel(sol.X(t), Pex(t)) for t in ts) < 1e-10  # measured 5e-13
    assert max(rel(sol.X_grid[k], Pex(sol.t_grid[k])) for k in range(sol.n_intervals)) < 1e-10
    L = sol.L(ts[1])
    assert L.shape == (2, 1) and rel(L, Pex(ts[1]) @ Cp(ts[1]).T) < 1e-10
    assert sol.K_grid.shape == (sol.n_intervals, 2, 1)
    mu_ref = np.sort_complex(np.exp(T * np.linalg.eigvals(A - Plti @ C.T @ C)))
    assert np.max(np.abs(np.sort_complex(sol.closed_loop_multipliers) - mu_ref)
                  / np.abs(mu_ref)) < 1e-8
    # forward filter equation dP/dt = A P + P A' - P C' C P + W by a central difference
    t0, d = 0.7, 1e-4
    Pdot = (sol.X(t0 + d) - sol.X(t0 - d)) / (2 * d)
    P0 = sol.X(t0)
    res = Ap(t0) @ P0 + P0 @ Ap(t0).T - P0 @ Cp(t0).T @ Cp(t0) @ P0 + np.eye(2) - Pdot
    assert np.linalg.norm(res) < 1e-6 * np.linalg.norm(P0)


def test_filter_equals_time_reversed_dual_control():
    """Filter(A, C, W, V)(t) == Control(A(-s)', C(-s)', W(-s), V(-s))(s = -t)."""
    rng = np.random.default_rng(7)
    n, p, T = 3, 2, 1.7
    A0, A1 = rng.standard_normal((n, n)), rng.standard_normal((n, n))
    C0, C1 = rng.standard_normal((p, n)), rng.standard_normal((p, n))
    w = 2 * math.pi / T

    def A(t):
        return A0 + A1 * math.sin(w * t)

    def C(t):
        return C0 + 0.5 * C1 * math.cos(w * t)

    def W(t):
        return np.diag([1.0, 2.0 + math.sin(w * t), 0.5])

    V = np.diag([0.3, 0.8])
    filt = periodic_care(A, C, W, V, T, kind="filter", n_intervals=24)
    ctrl = periodic_care(lambda s: A(-s % T).T, lambda s: C(-s % T).T, lambda s: W(-s % T), V, T,
                         n_intervals=24)
    for t in (0.0, 0.3, 1.1, 1.69):
        assert rel(filt.X(t), ctrl.X(-t)) < 1e-11
        assert rel(filt.K(t), ctrl.K(-t).T) < 1e-11
    assert rel(filt.X_grid[5], ctrl.X(-filt.t_grid[5])) < 1e-11
    mf = np.sort_complex(filt.closed_loop_multipliers)
    mc = np.sort_complex(ctrl.closed_loop_multipliers)
    assert np.max(np.abs(mf - mc)) < 1e-9 * np.max(np.abs(mc))


# ------------------------------------------------------------------------------------------------
# periodic DARE
# ------------------------------------------------------------------------------------------------


def _lift(As, Bs, Qs, Rs):
    """Cyclic lifted system of a K-periodic one (possibly varying dimensions)."""
    N = len(As)
    ns = [a.shape[1] for a in As]
    ms = [b.shape[1] for b in Bs]
    off = np.concatenate([[0], np.cumsum(ns)])
    moff = np.concatenate([[0], np.cumsum(ms)])
    Al = np.zeros((off[-1], off[-1]))
    Bl = np.zeros((off[-1], moff[-1]))
    for k in range(N):
        k1 = (k + 1) % N
        Al[off[k1]:off[k1 + 1], off[k]:off[k + 1]] = As[k]
        Bl[off[k1]:off[k1 + 1], moff[k]:moff[k + 1]] = Bs[k]
    return Al, Bl, sla.block_diag(*Qs), sla.block_diag(*Rs), off


def test_periodic_dare_against_lifted_dare_random():
    rng = np.random.default_rng(11)
    N, n, m = 5, 4, 2
    As = [rng.standard_normal((n, n)) for _ in range(N)]
    Bs = [rng.standard_normal((n, m)) for _ in range(N)]
    Qs = [(lambda C: C.T @ C)(rng.standard_normal((2, n))) for _ in range(N)]
    Rs = [np.diag(rng.uniform(0.5, 2.0, m)) for _ in range(N)]
    sol = periodic_dare(As, Bs, Qs, Rs)
    Al, Bl, Ql, Rl, off = _lift(As, Bs, Qs, Rs)
    Xl = sla.solve_discrete_are(Al, Bl, Ql, Rl)
    blocks = [Xl[off[k]:off[k + 1], off[k]:off[k + 1]] for k in range(N)]
    assert rel(sla.block_diag(*blocks), Xl) < 1e-12  # the lifted solution is block diagonal
    assert max(rel(sol.X(k), blocks[k]) for k in range(N)) < 1e-10
    assert sol.residual < 1e-12
    # gains and closed-loop multipliers
    for k in range(N):
        Xn = sol.X((k + 1) % N)
        Kk = np.linalg.solve(Rs[k] + Bs[k].T @ Xn @ Bs[k], Bs[k].T @ Xn @ As[k])
        assert rel(sol.K(k), Kk) < 1e-12
    Pcl = np.eye(n)
    for k in range(N):
        Pcl = (As[k] - Bs[k] @ sol.K(k)) @ Pcl
    ev = np.sort_complex(np.linalg.eigvals(Pcl))
    assert np.max(np.abs(np.sort_complex(sol.closed_loop_multipliers) - ev)) < 1e-10
    prop = periodic_dare(As, Bs, Qs, Rs, method="collapse-propagate")
    assert max(rel(prop.X(k), blocks[k]) for k in range(N)) < 1e-10


def test_pittelkau_discretised_periodic_dare():
    """Pittelkau's spacecraft sampled with zero-order hold at K = 120 steps per orbit (as in
    Varga's periodic DARE tests); B_k from one exponential of the plant augmented with the
    sin/cos generator of the magnetic field."""
    w = 0.00103448
    T = 2 * math.pi / w
    K = 120
    h = T / K
    M = np.zeros((6, 6))
    M[:4, :4] = [[0, 0, 5.318064566757217e-02, 0], [0, 0, 0, 5.318064566757217e-02],
                 [-1.352134256362805e-03, 0, 0, -7.099273035392090e-02],
                 [0, -7.557182037479544e-04, 3.781555288420663e-02, 0]]
    M[2, 4] = 0.1389735e-6  # b(t) = bs sin(wt) + bc cos(wt)
    M[3, 5] = -0.3701336e-7
    M[4, 5], M[5, 4] = w, -w
    Ed = sla.expm(M * h)
    Ad = Ed[:4, :4]
    Bs = [Ed[:4, 4:] @ np.array([[math.sin(w * k * h)], [math.cos(w * k * h)]]) for k in range(K)]
    q, r = np.diag([2.0, 1.0, 0.0, 0.0]), np.array([[1e-11]])
    s1 = periodic_dare([Ad] * K, Bs, [q] * K, [r] * K, method="collapse")
    s2 = periodic_dare([Ad] * K, Bs, [q] * K, [r] * K, method="collapse-propagate")
    assert s1.residual < 1e-12 and s2.residual < 1e-12  # measured 3e-14, 2e-15
    assert max(rel(s1.X(k), s2.X(k)) for k in range(K)) < 1e-11  # measured 5e-14
    mu = np.abs(s1.closed_loop_multipliers)
    assert mu[0] < 1e-6 and abs(mu[0] - np.abs(s2.closed_loop_multipliers[0])) < 1e-9 * mu[0]


HENCH_LAUB_X = [
    np.array([[1692.7251259363359, -1127.816750624224, 1083.275479202096],
              [-1127.816750624224, 751.8778337494826, -722.1836528013972],
              [1083.275479202096, -722.1836528013972, 1834.6970974985995]]),
    np.array([[24.133623390581963, -12.066811695290982, -30.17663161022556],
              [-12.066811695290982, 7.033405847645491, 15.08831580511278],
              [-30.17663161022556, 15.08831580511278, 195.27439257435933]]),
    np.array([[6.7676437032964377e03, -4.3962002762593002e04, 1.1187135142714587e03],
              [-4.3962002762593002e04, 2.8568907545372663e05, -7.3056862927228740e03],
              [1.1187135142714587e03, -7.3056862927228740e03, 1.9880173569804052e02]]),
]


def _hench_laub():
    As = [np.array([[-3.0, 2, 9], [0, 0, -4], [3, -2, 3]]),
          np.array([[6.0, -3, 0], [4, -2, 2], [2, -1, 4]]),
          np.array([[2.0, -3, -3], [4, -15, -3], [-2, 9, 1]])]
    Bs = [np.array([[1.0], [1], [0]]), np.array([[0.0], [1], [0]]), np.array([[0.0], [1], [1]])]
    Cs = [np.array([[1.0, 0, 0]]), np.array([[0.0, 1, 0]]), np.array([[0.0, 0, 1]])]
    return As, Bs, [c.T @ c for c in Cs], [np.eye(1)] * 3


@pytest.mark.parametrize("method", ["collapse", "collapse-propagate"])
def test_hench_laub_example2(method):
    As, Bs, Qs, Rs = _hench_laub()
    sol = periodic_dare(As, Bs, Qs, Rs, method=method)
    errs = [rel(sol.X(k), HENCH_LAUB_X[k]) for k in range(3)]
    assert max(errs) < 1e-10  # measured 1.9e-12 / 3.9e-12
    Al, Bl, Ql, Rl, _ = _lift(As, Bs, Qs, Rs)
    Xl = sla.solve_discrete_are(Al, Bl, Ql, Rl)
    assert max(rel(Xl[3 * k:3 * k + 3, 3 * k:3 * k + 3], HENCH_LAUB_X[k]) for k in range(3)) < 1e-9


def test_scalar_periodic_dare_exact_moebius():
    """Scalar N = 4 periodic DARE: X_0 is the fixed point of the composed Möbius maps."""
    a = [1.5, -0.3, 2.0, 0.9]
    b = [1.0, 0.2, 0.0, 2.0]
    q = [1.0, 0.0, 0.5, 2.0]
    r = [1.0, 3.0, 1.0, 0.1]
    sol = periodic_dare([[[x]] for x in a], [[[x]] for x in b], [[[x]] for x in q],
                        [[[x]] for x in r])
    with mp.workdps(40):
        P = mp.eye(2)
        for k in range(4):  # X_k = (M11 X_{k+1} + M12) / (M21 X_{k+1} + M22)
            ak, bk, qk, rk = (mp.mpf(v[k]) for v in (a, b, q, r))
            P = P * mp.matrix([[qk * bk**2 + ak**2 * rk, qk * rk], [bk**2, rk]])
        c2, c1, c0 = P[1, 0], P[1, 1] - P[0, 0], -P[0, 1]
        X0 = (-c1 + mp.sqrt(c1**2 - 4 * c2 * c0)) / (2 * c2)
    assert abs(sol.X(0)[0, 0] - float(X0)) < 1e-13 * float(X0)


def test_periodic_dare_varying_dimensions_against_lifted():
    rng = np.random.default_rng(5)
    ns = [3, 2, 4]
    ms = [1, 2, 1]
    N = 3
    As = [rng.standard_normal((ns[(k + 1) % N], ns[k])) for k in range(N)]
    Bs = [rng.standard_normal((ns[(k + 1) % N], ms[k])) for k in range(N)]
    Qs = [np.eye(ns[k]) for k in range(N)]
    Rs = [np.eye(ms[k]) for k in range(N)]
    sol = periodic_dare(As, Bs, Qs, Rs)
    Al, Bl, Ql, Rl, off = _lift(As, Bs, Qs, Rs)
    Xl = sla.solve_discrete_are(Al, Bl, Ql, Rl)
    for k in range(N):
        assert sol.X(k).shape == (ns[k], ns[k])
        assert rel(sol.X(k), Xl[off[k]:off[k + 1], off[k]:off[k + 1]]) < 1e-10
    assert sol.K(0).shape == (1, 3) and sol.K(1).shape == (2, 2)
    assert len(sol.closed_loop_multipliers) == ns[0]


def test_periodic_dare_filter_duality_and_recursion():
    rng = np.random.default_rng(9)
    N, n, p = 4, 3, 2
    As = [rng.standard_normal((n, n)) for _ in range(N)]
    Cs = [rng.standard_normal((p, n)) for _ in range(N)]
    Ws = [(lambda G: G @ G.T + 0.1 * np.eye(n))(rng.standard_normal((n, n))) for _ in range(N)]
    Vs = [np.diag(rng.uniform(0.5, 1.5, p)) for _ in range(N)]
    f = periodic_dare(As, Cs, Ws, Vs, kind="filter")
    # the forward predictor recursion with P_N = P_0
    for k in range(N):
        P = f.X(k)
        S = Vs[k] + Cs[k] @ P @ Cs[k].T
        Pn = As[k] @ P @ As[k].T + Ws[k] - As[k] @ P @ Cs[k].T @ np.linalg.solve(
            S, Cs[k] @ P @ As[k].T)
        assert rel(f.X((k + 1) % N), Pn) < 1e-12
        assert rel(f.L(k), As[k] @ P @ Cs[k].T @ np.linalg.inv(S)) < 1e-12
        assert rel(f.M(k), P @ Cs[k].T @ np.linalg.inv(S)) < 1e-12
    # dual control problem on the reversed, transposed sequence
    c = periodic_dare([As[N - 1 - j].T for j in range(N)], [Cs[N - 1 - j].T for j in range(N)],
                      [Ws[N - 1 - j] for j in range(N)], [Vs[N - 1 - j] for j in range(N)])
    for k in range(N):
        assert rel(f.X(k), c.X((N - k) % N)) < 1e-12
        assert rel(f.L(k), c.K(N - 1 - k).T) < 1e-12
    Pcl = np.eye(n)
    for k in range(N):
        Pcl = (As[k] - f.L(k) @ Cs[k]) @ Pcl
    ev = np.sort_complex(np.linalg.eigvals(Pcl))
    assert np.max(np.abs(np.sort_complex(f.closed_loop_multipliers) - ev)) < 1e-10
    assert np.all(np.abs(ev) < 1.0)


# ------------------------------------------------------------------------------------------------
# no stabilising solution, bad input
# ------------------------------------------------------------------------------------------------


def test_unstabilisable_care_raises():
    A = np.diag([1.0, -1.0])  # the unstable mode x1 is not reached by B
    with pytest.raises(SolverError, match="not stabilisable"):
        periodic_care(A, np.array([[0.0], [1.0]]), np.eye(2), np.eye(1), 1.0)


def test_periodic_unstabilisable_care_raises():
    def A(t):
        return np.array([[0.5 + 0.3 * math.sin(t), 0.0], [1.0, -1.0 + 0.2 * math.cos(t)]])

    def B(t):
        return np.array([[0.0], [1.0 + 0.5 * math.sin(t)]])

    with pytest.raises(SolverError, match="not stabilisable"):
        periodic_care(A, B, np.eye(2), np.eye(1), 2 * math.pi)


def test_boundary_mode_undetectable_care_raises():
    # x1' = 0: uncontrollable and unobserved mode on the imaginary axis
    A = np.diag([0.0, -1.0])
    with pytest.raises(SolverError, match="unit circle"):
        periodic_care(A, np.array([[0.0], [1.0]]), np.diag([0.0, 1.0]), np.eye(1), 1.0)


def test_unstabilisable_dare_raises():
    A = np.diag([2.0, 0.5])
    with pytest.raises(SolverError, match="not stabilisable"):
        periodic_dare([A, A], [np.array([[0.0], [1.0]])] * 2, [np.eye(2)] * 2, [np.eye(1)] * 2)
    with pytest.raises(SolverError, match="unit circle"):
        periodic_dare(np.diag([1.0, 0.5]), np.array([[0.0], [1.0]]), np.diag([0.0, 1.0]),
                      np.eye(1))


def test_shape_errors():
    A = np.zeros((6, 6))
    with pytest.raises(ConfigError, match=r"B\(t\) has shape \(6, 2\), expected \(6, 3\) to match R"):
        periodic_care(A, np.zeros((6, 2)), np.eye(6), np.eye(3), 1.0)
    with pytest.raises(ConfigError, match=r"B\(t\) has shape \(5, 3\), expected \(6, 3\) to match A"):
        periodic_care(A, np.zeros((5, 3)), np.eye(6), np.eye(3), 1.0)
    with pytest.raises(ConfigError, match=r"Q\(t\) has shape \(5, 5\), expected \(6, 6\)"):
        periodic_care(A, np.zeros((6, 3)), np.eye(5), np.eye(3), 1.0)
    with pytest.raises(ConfigError, match=r"C\(t\) has shape \(6, 2\), expected \(3, 6\)"):
        periodic_care(A, np.zeros((6, 2)), np.eye(6), np.eye(3), 1.0, kind="filter")
    with pytest.raises(ConfigError, match=r"A\(t\) has shape \(6, 5\)"):
        periodic_care(np.zeros((6, 5)), np.zeros((6, 3)), np.eye(6), np.eye(3), 1.0)

    def B(t):  # changes shape during the period
        return np.ones((2, 1)) if t < 0.5 else np.ones((2, 2))

    with pytest.raises(ConfigError, match=r"B\(t\) has shape \(2, 2\).*at t = "):
        periodic_care(-np.eye(2), B, np.eye(2), np.eye(1), 1.0, check_periodic=False)
    with pytest.raises(ConfigError, match=r"B\[1\] has shape \(2, 2\), expected \(2, 1\) to match R"):
        periodic_dare([np.eye(2)] * 2, [np.ones((2, 1)), np.ones((2, 2))], [np.eye(2)] * 2,
                      [np.eye(1)] * 2)
    with pytest.raises(ConfigError, match="different lengths"):
        periodic_dare([np.eye(2)] * 2, [np.ones((2, 1))] * 3, np.eye(2), np.eye(1))
    with pytest.raises(ConfigError, match=r"A\[1\] has shape \(3, 3\) but A\[0\] has 2 col"):
        periodic_dare([np.ones((3, 2)), np.ones((3, 3))], np.ones((3, 1)), np.eye(3), np.eye(1))


def test_value_errors():
    I2 = np.eye(2)
    b = np.ones((2, 1))
    with pytest.raises(ConfigError, match="not symmetric"):
        periodic_care(-I2, b, np.array([[1.0, 0.5], [0.0, 1.0]]), np.eye(1), 1.0)
    with pytest.raises(ConfigError, match="not positive definite"):
        periodic_care(-I2, b, I2, -np.eye(1), 1.0)
    with pytest.raises(ConfigError, match="not periodic"):
        periodic_care(lambda t: -I2 * (1.0 + t), b, I2, np.eye(1), 1.0)
    with pytest.raises(ConfigError, match="period_s"):
        periodic_care(-I2, b, I2, np.eye(1), 0.0)
    with pytest.raises(ConfigError, match="unknown option"):
        periodic_care(-I2, b, I2, np.eye(1), 1.0, rtoll=1e-9)
    with pytest.raises(ConfigError, match="kind"):
        periodic_care(-I2, b, I2, np.eye(1), 1.0, kind="observer")
    with pytest.raises(ConfigError, match="n_intervals"):
        periodic_care(-I2, b, I2, np.eye(1), 1.0, n_intervals=0)
    with pytest.raises(ConfigError, match="non-finite"):
        periodic_care(lambda t: -I2 * np.nan, b, I2, np.eye(1), 1.0)
    with pytest.raises(ConfigError, match="not positive semidefinite"):
        periodic_dare(I2, b, I2, -np.eye(1))
    with pytest.raises(ConfigError, match="not symmetric"):
        periodic_dare(I2, b, np.array([[1.0, 2.0], [0.0, 1.0]]), np.eye(1))


def test_result_object_is_frozen_and_vectorised():
    sol = periodic_care(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), np.eye(2),
                        np.eye(1), 2.0, n_intervals=8)
    assert sol.t_grid.shape == (8,) and sol.X_grid.shape == (8, 2, 2)
    assert sol.K_grid.shape == (8, 1, 2)
    assert sol.X(np.zeros((2, 3))).shape == (2, 3, 2, 2)
    assert sol.K([0.1, 0.2]).shape == (2, 1, 2)
    with pytest.raises(AttributeError):
        sol.period_s = 3.0  # type: ignore[misc]


def test_care_and_dare_solutions_are_read_the_same_way():
    """X, K, L are callables of the time (CARE, s) or of the step (DARE), with *_grid arrays."""
    A, B, Q, R, _ = _darex("1.1")
    sol = periodic_dare([A, 0.5 * A, A], [B] * 3, [Q] * 3, [R] * 3)
    assert sol.X_grid.shape == (3, 2, 2) and sol.K_grid.shape == (3, 1, 2)
    assert np.array_equal(sol.k_grid, [0, 1, 2])
    assert np.array_equal(sol.X(1), sol.X_grid[1]) and np.array_equal(sol.X(4), sol.X_grid[1])
    assert np.array_equal(sol.X(-1), sol.X_grid[2])  # periodic in k
    assert sol.X([0, 2]).shape == (2, 2, 2) and np.array_equal(sol.K(2), sol.K_grid[2])
    assert sol.M is None and np.array_equal(sol.L(0), sol.K_grid[0])
    with pytest.raises(ConfigError, match="integer step index"):
        sol.X(0.5)
    # the former list interface was removed before 1.0 (CHANGELOG): call X(k) or read X_grid
    with pytest.raises(TypeError):
        sol.X[1]
    with pytest.raises(TypeError):
        len(sol.X)
    filt = periodic_dare([A.T] * 2, [B.T] * 2, [Q] * 2, [R] * 2, kind="filter")
    assert filt.M_grid.shape == (2, 2, 1) and np.array_equal(filt.M(3), filt.M_grid[1])
    assert filt.L_grid is filt.K_grid
    care = periodic_care(A - np.eye(2), B, Q, R, 1.0, n_intervals=4)
    assert care.X_grid.shape == (4, 2, 2)
    assert np.allclose(care.X(care.t_grid[1]), care.X_grid[1], rtol=1e-12, atol=0)


def test_runtime_budget_small_problem():
    """A typical small time-varying problem solves well under a second of CPU."""
    _, _, Ap, Bp, _, T = _johansson()
    t0 = time.process_time()
    periodic_care(Ap, Bp, np.eye(2), np.eye(1), T)
    assert time.process_time() - t0 < 5.0  # measured ~0.4 s of CPU on the 2-core machine
