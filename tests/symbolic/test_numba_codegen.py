"""Numba kernels generated from CasADi SX Functions against CasADi's own evaluation."""

from __future__ import annotations

import math
import re
import threading

import casadi as ca
import numba
import numpy as np
import pytest

from saddlectl.errors import ConfigError, SolverError
from saddlectl.symbolic import kernel_cache
from saddlectl.symbolic import numba_codegen as ncg
from saddlectl.symbolic.numba_codegen import numba_kernel, numba_source, vectorized

RTOL = 1e-13


@pytest.fixture(scope="module", autouse=True)
def _kernel_cache_dir(request, tmp_path_factory):
    """Keep the generated kernel modules out of the user's cache.

    They go to pytest's cache directory when the cache plugin is active, so that a second run
    loads numba's machine code instead of compiling it again (the files are named by a hash of
    their content, so they cannot be stale), else to a temporary directory. The caching tests
    below use their own empty directories.
    """
    cache = getattr(request.config, "cache", None)
    path = cache.mkdir("saddlectl_numba_kernels") if cache else tmp_path_factory.mktemp("kernels")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SADDLECTL_CACHE_DIR", str(path))
        yield


# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------


def casadi_eval(func: ca.Function, inputs: list[np.ndarray]) -> list[np.ndarray]:
    """Reference: evaluate ``func`` row by row with CasADi, dense column-major rows."""
    nrow = inputs[0].shape[0] if inputs else 1
    outs = [np.empty((nrow, func.numel_out(j))) for j in range(func.n_out())]
    for r in range(nrow):
        args = []
        for i, a in enumerate(inputs):
            sp = func.sparsity_in(i)
            args.append(ca.DM(sp, a[r][np.asarray(sp.find(), dtype=int)]))
        res = func.call(args)
        for j in range(func.n_out()):
            outs[j][r] = ca.DM(res[j]).full().ravel(order="F")
    return outs


def kernel_eval(kernel, func: ca.Function, inputs: list[np.ndarray], fill=np.nan):
    """Call the per-point kernel from Python on every row (outputs prefilled with ``fill``)."""
    nrow = inputs[0].shape[0]
    outs = [np.full((nrow, func.numel_out(j)), fill) for j in range(func.n_out())]
    for r in range(nrow):
        kernel(*[np.ascontiguousarray(a[r]) for a in inputs], *[o[r] for o in outs])
    return outs


def assert_matches(got: list[np.ndarray], want: list[np.ndarray], rtol: float = RTOL) -> None:
    """Same nan/inf pattern; finite entries within ``rtol`` of the output's scale."""
    assert len(got) == len(want)
    for j, (g, w) in enumerate(zip(got, want, strict=True)):
        assert g.shape == w.shape, j
        np.testing.assert_array_equal(np.isnan(g), np.isnan(w), err_msg=f"nan pattern, out {j}")
        inf = np.isinf(w)
        np.testing.assert_array_equal(g[inf], w[inf], err_msg=f"infinities, out {j}")
        fin = np.isfinite(w)
        scale = np.max(np.abs(w[fin]), initial=0.0)
        np.testing.assert_allclose(g[fin], w[fin], rtol=rtol, atol=rtol * scale, err_msg=f"{j}")


def op_ids(func: ca.Function) -> set[int]:
    return {int(func.instruction_id(k)) for k in range(func.n_instructions())}


SUPPORTED = (set(ncg._UNARY) | set(ncg._BINARY)) - {ca.OP_ASSIGN}  # SX never emits ASSIGN


# ---------------------------------------------------------------------------------------------
# every operation, valid domains
# ---------------------------------------------------------------------------------------------


def _all_ops_function() -> ca.Function:
    a = ca.SX.sym("a", 4)
    b = ca.SX.sym("b")
    u, v, w, s = a[0], a[1], a[2], a[3]  # u in (0.1, 0.9), v in (-0.9, 0.9), w in (1.1, 3)
    p = b  # p in (0.5, 2)
    lt = s < v
    exprs = [
        u + s, u - s, u * s, s / p, -s, ca.exp(v), ca.log(w), w**p, w**2.5, w**-1.5,
        ca.sqrt(w), s**2, 2 * s, ca.sin(s), ca.cos(s), ca.tan(v), ca.asin(v), ca.acos(v),
        ca.atan(s), lt, s <= v, ca.floor(s) == ca.floor(v), ca.floor(s) != ca.floor(v),
        ca.logic_not(lt), ca.logic_and(lt, u < p), ca.logic_or(lt, u < p), ca.logic_not(s),
        ca.floor(s), ca.ceil(s), ca.fmod(s, p), ca.fabs(s), ca.sign(s), ca.copysign(u, s),
        ca.if_else(lt, s, v), ca.erf(s), ca.fmin(s, v), ca.fmax(s, v), 1 / p, ca.sinh(s),
        ca.cosh(s), ca.tanh(s), ca.asinh(s), ca.acosh(w), ca.atanh(v), ca.atan2(s, v),
        ca.hypot(s, v), ca.log1p(u), ca.expm1(v), ca.erfinv(v), ca.remainder(s, p),
    ]  # fmt: skip
    return ca.Function("all_ops", [a, b], [ca.vertcat(*exprs[:25]), ca.vertcat(*exprs[25:])])


def _all_ops_points(n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(1234)
    a = np.column_stack(
        [
            rng.uniform(0.1, 0.9, n),
            rng.uniform(-0.9, 0.9, n),
            rng.uniform(1.1, 3.0, n),
            rng.uniform(-3.0, 3.0, n),
        ]
    )
    a[:8, 3] = a[:8, 1]  # ties: s == v
    a[8:12, 3] = [-2.0, 0.0, 1.0, 2.5]  # integers and a half-way remainder
    b = rng.uniform(0.5, 2.0, (n, 1))
    b[8:12, 0] = [1.0, 0.5, 2.0, 2.0]
    return [a, b]


@pytest.fixture(scope="module")
def all_ops():
    func = _all_ops_function()
    return func, numba_kernel(func)


def test_all_ops_function_covers_every_supported_op(all_ops):
    func, _ = all_ops
    missing = SUPPORTED - op_ids(func)
    assert not missing, sorted(ncg._op_name(op) for op in missing)


def test_all_ops_match_casadi(all_ops):
    func, kernel = all_ops
    pts = _all_ops_points(200)
    want = casadi_eval(func, pts)
    assert_matches(kernel_eval(kernel, func, pts), want)
    # the comparisons and logical operations are exercised both ways
    flags = want[0][:, 19:25]
    assert np.all(flags.min(axis=0) == 0.0) and np.all(flags.max(axis=0) == 1.0)


def test_ieee_special_values_match_casadi():
    """nan, +-inf, signed zeros, division by zero: no exception, CasADi's scalar semantics."""
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    unary = [
        -a, ca.exp(a), ca.log(a), ca.sqrt(a), a**2, 2 * a, ca.sin(a), ca.cos(a), ca.tan(a),
        ca.asin(a), ca.acos(a), ca.atan(a), ca.logic_not(a), ca.floor(a), ca.ceil(a),
        ca.fabs(a), ca.sign(a), ca.erf(a), 1 / a, ca.sinh(a), ca.cosh(a), ca.tanh(a),
        ca.asinh(a), ca.acosh(a), ca.atanh(a), ca.log1p(a), ca.expm1(a), ca.erfinv(a),
        a**2.5, a**-1.5,
    ]  # fmt: skip
    binary = [
        a + b, a - b, a * b, a / b, a**b, a < b, a <= b, a == b, a != b, ca.logic_and(a, b),
        ca.logic_or(a, b), ca.fmod(a, b), ca.copysign(a, b), ca.if_else(a, b, 0),
        ca.fmin(a, b), ca.fmax(a, b), ca.atan2(a, b), ca.hypot(a, b), ca.remainder(a, b),
    ]  # fmt: skip
    func = ca.Function("special", [a, b], [ca.vertcat(*unary), ca.vertcat(*binary)])
    assert SUPPORTED - op_ids(func) == set()
    vals = [-np.inf, -3.5, -1.0, -0.5, -0.0, 0.0, 0.5, 1.0, 2.5, 7.0, np.inf, np.nan]
    grid = np.array([(x, y) for x in vals for y in vals])
    pts = [grid[:, :1].copy(), grid[:, 1:].copy()]
    with np.errstate(all="ignore"):
        want = casadi_eval(func, pts)
    got = vectorized(func, parallel=False)(*pts)
    assert_matches(list(got), want)
    assert np.isnan(got[0]).any() and np.isinf(got[0]).any()


# ---------------------------------------------------------------------------------------------
# random-ish expression graphs
# ---------------------------------------------------------------------------------------------

# (arity, builder); builders map their operands into the op's domain with bounded wrappers
_RANDOM_OPS = [
    (2, lambda x, y: x + y),
    (2, lambda x, y: x - y),
    (2, lambda x, y: ca.sin(x) * y),
    (2, lambda x, y: x / (1.5 + ca.cos(y))),
    (1, lambda x: -x),
    (1, lambda x: ca.exp(ca.sin(x))),
    (1, lambda x: ca.log(1.25 + ca.sin(x))),
    (2, lambda x, y: (1.5 + ca.sin(x)) ** ca.cos(y)),
    (1, lambda x: (1.5 + ca.cos(x)) ** 1.7),
    (1, lambda x: ca.sqrt(ca.fabs(x))),
    (1, lambda x: ca.sin(x) ** 2),
    (1, lambda x: 2 * x),
    (1, ca.cos),
    (1, lambda x: ca.tan(0.7 * ca.sin(x))),
    (1, lambda x: ca.asin(0.9 * ca.tanh(x))),
    (1, lambda x: ca.acos(0.9 * ca.tanh(x))),
    (1, ca.atan),
    (2, lambda x, y: ca.if_else(x < y, x, y)),
    (2, lambda x, y: (x <= y) + 0.5 * ca.logic_or(x < 0, y > 0) - ca.logic_and(x > 0, y < 1)),
    (1, lambda x: ca.floor(3 * ca.sin(x)) + ca.ceil(2 * ca.cos(x))),
    (2, lambda x, y: ca.fmod(x, 0.75 + ca.sin(y) ** 2)),
    (2, lambda x, y: ca.copysign(ca.sin(x), y) + ca.sign(x - y)),
    (1, ca.erf),
    (2, lambda x, y: ca.fmin(x, y) - 0.5 * ca.fmax(x, y)),
    (1, lambda x: 1 / (2 + ca.sin(x))),
    (1, lambda x: ca.sinh(ca.sin(x)) + ca.cosh(ca.cos(x))),
    (1, ca.tanh),
    (1, ca.asinh),
    (1, lambda x: ca.acosh(2.0 + ca.sin(x))),
    (1, lambda x: ca.atanh(0.8 * ca.sin(x))),
    (2, ca.atan2),
    (2, ca.hypot),
    (1, lambda x: ca.log1p(0.5 * ca.sin(x))),
    (1, lambda x: ca.expm1(ca.cos(x))),
    (1, lambda x: ca.erfinv(0.95 * ca.tanh(x))),
    (2, lambda x, y: ca.remainder(x, 0.5 + ca.cos(y) ** 2)),
    (2, lambda x, y: ca.logic_not(x > y) * y),
    (2, lambda x, y: (ca.floor(2 * x) == ca.floor(2 * y)) - (ca.ceil(x) != ca.ceil(y))),
]


def _random_graph(seed: int, n_passes: int) -> ca.Function:
    """Each pass applies every builder once, in a random order, to randomly chosen nodes."""
    rng = np.random.default_rng(seed)
    x = ca.SX.sym("x", 3)
    m = ca.SX.sym("m", 2, 2)
    t = ca.SX.sym("t")
    pool = [x[0], x[1], x[2], m[0, 0], m[1, 0], m[0, 1], m[1, 1], t]
    order = np.concatenate([rng.permutation(len(_RANDOM_OPS)) for _ in range(n_passes)])
    for op_index in order:
        arity, build = _RANDOM_OPS[op_index]
        # favour recent nodes so that the graph is deep, not only wide
        idx = [len(pool) - 1 - min(int(rng.exponential(6.0)), len(pool) - 1) for _ in range(arity)]
        if arity == 2 and idx[0] == idx[1]:  # x < x and the like would be simplified away
            idx[1] = idx[0] - 1
        node = build(*[pool[i] for i in idx])
        pool.append(ca.tanh(node) if rng.random() < 0.2 else node)
    outs = [
        ca.vertcat(*pool[-5:]),
        ca.reshape(ca.vertcat(*pool[-11:-5]), 2, 3),
        ca.sum1(ca.vertcat(*pool[8:])),
    ]
    return ca.Function(f"random_{seed}", [x, m, t], outs)


def test_random_graph_matches_casadi():
    func = _random_graph(seed=7, n_passes=1)
    assert func.n_instructions() > 150
    assert SUPPORTED - op_ids(func) == set()
    rng = np.random.default_rng(99)
    pts = [rng.normal(size=(60, 3)), rng.normal(size=(60, 4)), rng.uniform(-2, 2, (60, 1))]
    want = casadi_eval(func, pts)
    assert all(np.isfinite(w).all() for w in want)  # the domains were respected
    got = vectorized(func, parallel=False)(*pts)
    assert_matches(list(got), want)


# ---------------------------------------------------------------------------------------------
# shapes, sparsity, AD graphs
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def matrix_function():
    a = ca.SX.sym("A", 2, 3)
    b = ca.SX.sym("b", 3)
    s = ca.SX.sym("s")
    return ca.Function(
        "matrix_io",
        [a, b, s],
        [a @ b * s, a.T * s, a @ a.T, ca.sum1(ca.sum2(a)) + s],
        ["A", "b", "s"],
        ["Ab", "At", "AAt", "tot"],
    )


def test_matrix_io_is_column_major(matrix_function):
    func = matrix_function
    kernel = numba_kernel(func)
    rng = np.random.default_rng(5)
    amat, bvec, s = rng.normal(size=(2, 3)), rng.normal(size=3), 1.7
    args = [amat.ravel(order="F"), bvec, np.array([s])]
    outs = [np.full(func.numel_out(j), np.nan) for j in range(func.n_out())]
    kernel(*args, *outs)
    # against numpy, independently of CasADi
    np.testing.assert_allclose(outs[0], amat @ bvec * s, rtol=RTOL)
    np.testing.assert_allclose(outs[1].reshape(3, 2, order="F"), amat.T * s, rtol=RTOL)
    np.testing.assert_allclose(outs[2].reshape(2, 2, order="F"), amat @ amat.T, rtol=RTOL)
    np.testing.assert_allclose(outs[3], [amat.sum() + s], rtol=RTOL)
    # and against CasADi at many points
    pts = [rng.normal(size=(40, 6)), rng.normal(size=(40, 3)), rng.normal(size=(40, 1))]
    assert_matches(kernel_eval(kernel, func, pts), casadi_eval(func, pts))


def test_structurally_sparse_input_and_outputs():
    lower = ca.SX.sym("L", ca.Sparsity.lower(3))
    d = ca.SX(3, 3)
    for i in range(3):
        d[i, i] = 2 * lower[i, i]
    corner = ca.SX(4, 5)  # 19 structural zeros: filled by a slice, not one store each
    corner[1, 2] = ca.sin(lower[2, 0])
    func = ca.Function("sparse_io", [lower], [d, ca.SX(2, 2), lower.T @ lower, corner])
    assert func.nnz_out(0) == 3 and func.nnz_out(1) == 0 and func.nnz_out(3) == 1
    kernel = numba_kernel(func)
    src = numba_source(func)
    for pos in (3, 6, 7):  # structural zeros of the lower-triangular input are never read
        assert f"in_0[{pos}]" not in src
    rng = np.random.default_rng(11)
    dense = np.tril(rng.normal(size=(30, 3, 3))).transpose(0, 2, 1).reshape(30, 9)
    pts = [np.ascontiguousarray(dense)]
    got = kernel_eval(kernel, func, pts, fill=np.nan)  # zeros must be written, not skipped
    want = casadi_eval(func, pts)
    assert_matches(got, want)
    off_diagonal = [1, 2, 3, 5, 6, 7]
    assert np.all(got[0][:, off_diagonal] == 0.0) and np.all(got[1] == 0.0)
    assert "out_3[:] = 0.0" in src and "out_0[1] = 0.0" in src
    assert np.all(np.delete(got[3], 9, axis=1) == 0.0) and np.all(got[3][:, 9] != 0.0)


def test_jacobian_gradient_hessian_ad_graphs():
    q = ca.SX.sym("q", 3)
    p = ca.SX.sym("p", 2)
    r2 = q[0] ** 2 + (1 + p[1]) * q[1] ** 2
    pot = -p[0] * ca.exp(-2 * r2) / (1 + q[2] ** 2) + 0.1 * ca.sin(q[0] * q[2]) ** 2
    force = -ca.gradient(pot, q)
    hess, _ = ca.hessian(pot, q)
    sparse_jac = ca.jacobian(ca.vertcat(ca.sin(q[0]), q[1] * q[2], q[2] ** 3), q)
    func = ca.Function(
        "ad", [q, p], [force, ca.jacobian(force, q), hess, sparse_jac, ca.jacobian(force, p)]
    )
    assert func.nnz_out(3) < 9  # the Jacobian is structurally sparse
    kernel = numba_kernel(func)
    rng = np.random.default_rng(3)
    pts = [rng.normal(scale=0.7, size=(50, 3)), rng.uniform(0.5, 2.0, size=(50, 2))]
    got = kernel_eval(kernel, func, pts)
    assert_matches(got, casadi_eval(func, pts))
    np.testing.assert_allclose(got[1], -got[2], rtol=RTOL, atol=RTOL)  # J(force) = -H


def test_unused_input_and_constant_outputs():
    x, unused, y = ca.SX.sym("x", 2), ca.SX.sym("unused", 3), ca.SX.sym("y")
    func = ca.Function("unused", [x, unused, y], [x * y, ca.DM([[1.5, -2.0], [0.0, 3.25]])])
    src = numba_source(func)
    assert "in_1[" not in src and "in_0[0]" in src and "in_2[0]" in src
    kernel = numba_kernel(func)
    rng = np.random.default_rng(8)
    pts = [rng.normal(size=(10, 2)), np.full((10, 3), np.nan), rng.normal(size=(10, 1))]
    got = kernel_eval(kernel, func, pts)
    assert_matches(got, casadi_eval(func, [pts[0], np.zeros((10, 3)), pts[2]]))
    assert np.all(np.isfinite(got[0]))
    np.testing.assert_array_equal(got[1], np.tile([1.5, 0.0, -2.0, 3.25], (10, 1)))


def test_constants_round_trip_exactly():
    x = ca.SX.sym("x")
    consts = [0.1, 1 / 3, math.pi, 1e-300, -2.5e300, 5e-324, 123456789.123456789]
    func = ca.Function("consts", [x], [ca.vertcat(*[c * x for c in consts]), x * ca.inf])
    src = numba_source(func)
    for c in consts:
        assert repr(c) in src
    assert "math.inf" in src
    out0, out1 = np.empty(len(consts)), np.empty(1)
    numba_kernel(func)(np.array([1.0]), out0, out1)
    assert out0.tolist() == consts and out1[0] == math.inf


def test_mx_function_is_expanded():
    a = ca.MX.sym("a", 2)
    mat = ca.MX.sym("M", 2, 2)
    func = ca.Function("mxf", [a, mat], [ca.sin(mat @ a) + ca.dot(a, a), ca.trace(mat) * a])
    assert not func.is_a("SXFunction")
    kernel = numba_kernel(func)
    rng = np.random.default_rng(4)
    pts = [rng.normal(size=(20, 2)), rng.normal(size=(20, 4))]
    assert_matches(kernel_eval(kernel, func, pts), casadi_eval(func, pts))


# ---------------------------------------------------------------------------------------------
# errors
# ---------------------------------------------------------------------------------------------


def test_unsupported_op_raises_naming_it():
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    func = ca.Function("dbg", [x, y], [x.printme(y) * 2])
    with pytest.raises(SolverError, match="OP_PRINTME"):
        numba_source(func)
    with pytest.raises(SolverError, match="OP_PRINTME"):
        numba_kernel(func)


def test_embedded_call_raises():
    x = ca.SX.sym("x")
    inner = ca.Function("inner", [x], [ca.sin(x) * 2], {"never_inline": True})
    outer = ca.Function("outer", [x], [inner(x) + 1])
    assert ca.OP_CALL in op_ids(outer)
    with pytest.raises(SolverError, match="OP_CALL"):
        numba_source(outer)
    # an MX function whose expansion keeps a call (a lookup table) is refused the same way
    xm = ca.MX.sym("x")
    table = ca.interpolant("table", "linear", [np.linspace(0.0, 1.0, 5)], np.arange(5.0))
    with pytest.raises(SolverError, match="OP_CALL"):
        numba_source(ca.Function("lut", [xm], [table(xm)]))


def test_non_expandable_and_free_and_non_function_raise():
    amat, b = ca.MX.sym("A", 2, 2), ca.MX.sym("b", 2)
    func = ca.Function("lin", [amat, b], [ca.solve(amat, b, "qr")])
    with pytest.raises(SolverError, match="cannot be expanded"):
        numba_source(func)
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    free = ca.Function("free", [x], [x + y], {"allow_free": True})
    with pytest.raises(SolverError, match="free variables"):
        numba_kernel(free)
    with pytest.raises(SolverError, match=r"casadi\.Function"):
        numba_kernel(x)


def test_kernel_names():
    x = ca.SX.sym("x")
    func = ca.Function("kern_v2", [x], [2 * x])
    assert "\ndef kern_v2(in_0, out_0):\n" in numba_source(func)
    for casadi_name, default in (("lambda", "k_lambda"), ("w1", "k_w1"), ("out_0", "k_out_0")):
        renamed = ca.Function(casadi_name, [x], [2 * x])
        assert f"\ndef {default}(in_0, out_0):\n" in numba_source(renamed)
    assert "\ndef twice_x(in_0, out_0):\n" in numba_source(func, "twice_x")
    for bad in ("in_0", "w3", "class", "2x", "math", "a b"):
        with pytest.raises(ConfigError, match="kernel name"):
            numba_source(func, bad)
        with pytest.raises(ConfigError, match="kernel name"):
            numba_kernel(func, bad)


def test_source_is_plain_python(all_ops):
    """The generated source runs uncompiled too (a debugging aid) and agrees with the kernel."""
    func, kernel = all_ops
    namespace: dict = {}
    exec(numba_source(func, "py_all_ops"), namespace)
    pts = _all_ops_points(16)
    assert_matches(kernel_eval(namespace["py_all_ops"], func, pts), kernel_eval(kernel, func, pts))


def test_source_compiles_with_plain_njit():
    """What a caller appending its own code to the source does (e.g. the simulator's stepper)."""
    x = ca.SX.sym("x", 2)
    func = ca.Function("helpers", [x], [ca.vertcat(ca.sign(x[0]), ca.fmin(x[0], x[1]))])
    src = numba_source(func, "rhs")
    assert ncg.HELPERS_FINGERPRINT in src and "_sx_sign = jit_helper('_sx_sign')" in src
    namespace: dict = {}
    exec(src, namespace)
    rhs = numba.njit(error_model="numpy")(namespace["rhs"])
    out = np.empty(2)
    rhs(np.array([np.nan, -3.0]), out)
    assert np.isnan(out[0]) and out[1] == -3.0


# ---------------------------------------------------------------------------------------------
# use from njit code, batch evaluator
# ---------------------------------------------------------------------------------------------


def test_callable_from_njit_code(matrix_function):
    func = matrix_function
    kernel = numba_kernel(func)

    @numba.njit
    def total(amats, b, s):  # (prange use is covered by the vectorized batch evaluator)
        n = amats.shape[0]
        acc = np.empty(n)
        o0, o1, o2, o3 = np.empty(2), np.empty(6), np.empty(4), np.empty(1)
        for r in range(n):
            kernel(amats[r], b, s, o0, o1, o2, o3)
            acc[r] = o3[0]
        return acc

    rng = np.random.default_rng(2)
    amats = rng.normal(size=(64, 6))
    got = total(amats, np.ones(3), np.array([0.25]))
    np.testing.assert_allclose(got, amats.sum(axis=1) + 0.25, rtol=RTOL)


def test_vectorized_shapes_broadcasting_and_errors(matrix_function):
    func = matrix_function
    rng = np.random.default_rng(6)
    amats, bvec = rng.normal(size=(33, 6)), rng.normal(size=3)
    par = vectorized(func)
    ser = vectorized(func, parallel=False)
    assert par.parallel and not ser.parallel and par.kernel is numba_kernel(func)
    got = par(amats, bvec, 2.0)  # 1-D and scalar inputs are shared by all rows
    assert [g.shape for g in got] == [(33, 2), (33, 6), (33, 4), (33, 1)]
    want = casadi_eval(func, [amats, np.tile(bvec, (33, 1)), np.full((33, 1), 2.0)])
    assert_matches(list(got), want)
    for g, h in zip(got, ser(amats, bvec, 2.0), strict=True):
        np.testing.assert_array_equal(g, h)
    assert [g.shape for g in par(amats[0], bvec, 2.0, n=3)] == [(3, 2), (3, 6), (3, 4), (3, 1)]
    with pytest.raises(ConfigError, match="expected 3 inputs"):
        par(amats, bvec)
    with pytest.raises(ConfigError, match="input 1"):
        par(amats, np.ones(4), 2.0)
    with pytest.raises(ConfigError, match="different numbers of rows"):
        par(amats, np.ones((5, 3)), 2.0)


# ---------------------------------------------------------------------------------------------
# caching
# ---------------------------------------------------------------------------------------------


def test_in_process_cache_returns_same_dispatcher(matrix_function):
    first = numba_kernel(matrix_function)
    assert numba_kernel(matrix_function) is first
    a, b, s = ca.SX.sym("A", 2, 3), ca.SX.sym("b", 3), ca.SX.sym("s")
    rebuilt = ca.Function(
        "matrix_io",
        [a, b, s],
        [a @ b * s, a.T * s, a @ a.T, ca.sum1(ca.sum2(a)) + s],
        ["A", "b", "s"],
        ["Ab", "At", "AAt", "tot"],
    )
    assert numba_kernel(rebuilt) is first  # equal serialization, same kernel
    assert numba_kernel(matrix_function, "other_name") is not first


def test_disk_cache_file_and_numba_cache_reuse(monkeypatch, tmp_path):
    cache = tmp_path / "kc"
    monkeypatch.setenv("SADDLECTL_CACHE_DIR", str(cache))
    x = ca.SX.sym("x", 2)
    func = ca.Function("disk_cached", [x], [ca.cosh(x[0]) * x[1] - 0.123456789])
    kernel = numba_kernel(func)
    files = sorted(cache.glob("*.py"))
    assert len(files) == 1 and re.fullmatch(r"_saddlectl_kernel_[0-9a-f]{40}\.py", files[0].name)
    text = files[0].read_text()
    assert text.startswith(numba_source(func)) and "cache=True" in text
    assert not list(cache.glob("*.tmp"))
    out = np.empty(1)
    kernel(np.array([0.5, 2.0]), out)
    assert out[0] == math.cosh(0.5) * 2.0 - 0.123456789
    assert list((cache / "__pycache__").glob("*.nbi"))  # numba's on-disk index

    # a fresh in-process cache (as in a new process): the file is reused, not rewritten,
    # and numba loads the machine code from disk instead of compiling
    mtime = files[0].stat().st_mtime_ns
    monkeypatch.setattr(ncg, "_MODULES", {})
    again = numba_kernel(func)
    assert again is not kernel
    again(np.array([0.5, 2.0]), out)
    assert out[0] == math.cosh(0.5) * 2.0 - 0.123456789
    assert files[0].stat().st_mtime_ns == mtime
    assert sum(again.stats.cache_hits.values()) == 1 and not again.stats.cache_misses


def test_unwritable_cache_dir_falls_back_to_memory(monkeypatch, tmp_path):
    blocker = tmp_path / "not_a_dir"
    blocker.write_text("")
    monkeypatch.setenv("SADDLECTL_CACHE_DIR", str(blocker / "kernels"))
    x = ca.SX.sym("x")
    func = ca.Function("uncached", [x], [ca.atan(x) * 3.0])
    with pytest.warns(RuntimeWarning, match="without on-disk caching"):
        kernel = numba_kernel(func)
    out = np.empty(1)
    kernel(np.array([0.3]), out)
    assert out[0] == math.atan(0.3) * 3.0
    assert not blocker.read_text() and not list(tmp_path.glob("**/*.py"))


def test_concurrent_writes_of_the_same_file(tmp_path):
    path = tmp_path / "sub" / "mod.py"
    text = "x = 1\n" * 2000
    errors = []

    def write():
        try:
            for _ in range(20):
                kernel_cache.write_atomic(path, text)
        except Exception as err:  # pragma: no cover - reported below
            errors.append(err)

    threads = [threading.Thread(target=write) for _ in range(6)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors
    assert path.read_text() == text
    assert [p.name for p in path.parent.iterdir()] == ["mod.py"]
