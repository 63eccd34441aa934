"""Scalar helper functions of the generated numba kernels (operations that need a branch).

The kernels of :mod:`saddlectl.symbolic.numba_codegen` and the simulator's steppers bind these by
name (``_sx_sign = jit_helper('_sx_sign')``); their source is fingerprinted into every generated
module so that the on-disk cache sees a change of them.
"""

from __future__ import annotations

import hashlib
import inspect
import math
import threading
from typing import Any

import numpy as np

#: Options of :func:`numba.njit` for the generated per-evaluation kernels. ``inline`` is not
#: among them: it defaults to numba's "never" (see the ``inline`` argument of
#: :func:`numba_kernel`). Measured on the 363-instruction gradient of
#: ``benchmarks/bench_codegen.py``: ``inline="always"`` made an RK4-like caller (4 kernel calls)
#: compile in 8.6-11 s instead of 0.8-0.9 s, for a speed change within the noise (-10 % to
#: +10 %; up to +20 % in a bare loop with loop-invariant inputs).
KERNEL_JIT_OPTIONS: dict[str, Any] = {
    "cache": True,
    "fastmath": False,
    "error_model": "numpy",
    "nogil": True,
}

_LOCK = threading.RLock()

# Helper functions for the operations that need a branch or several statements. The generated
# source imports their njit versions (``jit_helper``): compiled once per machine (numba's
# on-disk cache) and shared by every kernel, they keep the kernel body a single basic block
# (a conditional expression in it would split it, which numba compiles markedly more slowly),
# and LLVM inlines them. The generated source stays runnable as plain Python, numba
# dispatchers being callable from Python.


def _sx_sign(x):
    """CasADi's sign: x < 0 ? -1 : x > 0 ? 1 : x (so sign(nan) is nan, sign(-0.0) is -0.0)."""
    if x < 0.0:
        return -1.0
    if x > 0.0:
        return 1.0
    return x


def _sx_if_else_zero(c, y):
    """CasADi's if_else_zero: c == 0 ? 0 : y (nan counts as true)."""
    if c == 0.0:
        return 0.0
    return y


def _sx_fmin(x, y):
    """C fmin: the smaller operand, a nan operand being ignored."""
    if x != x or y < x:
        return y
    return x


def _sx_fmax(x, y):
    """C fmax: the larger operand, a nan operand being ignored."""
    if x != x or y > x:
        return y
    return x


def _sx_remainder(x, y):
    """IEEE 754 remainder of x by y, as C ``remainder`` (the fdlibm algorithm)."""
    if x != x or y != y or y == 0.0 or math.isinf(x):
        return math.nan
    p = math.fabs(y)
    if math.isinf(p):
        return x
    if p <= 8.98846567431158e307:  # DBL_MAX / 2
        x2 = np.fmod(x, p + p)
    else:
        x2 = x
    a = math.fabs(x2)
    if p < 4.450147717014403e-308:  # 2 * DBL_MIN
        if a + a > p:
            a -= p
            if a + a >= p:
                a -= p
    else:
        half = 0.5 * p
        if a > half:
            a -= p
            if a >= half:
                a -= p
    return -a if math.copysign(1.0, x) < 0.0 else a


def _sx_erfinv(x):
    """Inverse error function, the same algorithm as CasADi's own (casadi/core/calculus.hpp).

    As in CasADi, the branch x < -0.7 is not polished by Newton steps (about 1e-8 accurate).
    """
    if x >= 1.0:
        return math.inf if x == 1.0 else math.nan
    if x <= -1.0:
        return -math.inf if x == -1.0 else math.nan
    if x < -0.7:
        z = math.sqrt(-math.log((1.0 + x) / 2.0))
        return -(((1.641345311 * z + 3.429567803) * z - 1.624906493) * z - 1.970840454) / (
            (1.637067800 * z + 3.543889200) * z + 1.0
        )
    if x < 0.7:
        z = x * x
        y = (
            x
            * (((-0.140543331 * z + 0.914624893) * z - 1.645349621) * z + 0.886226899)
            / ((((-0.329097515 * z + 0.012229801) * z + 1.442710462) * z - 2.118377725) * z + 1.0)
        )
    else:
        z = math.sqrt(-math.log((1.0 - x) / 2.0))
        y = (((1.641345311 * z + 3.429567803) * z - 1.624906493) * z - 1.970840454) / (
            (1.637067800 * z + 3.543889200) * z + 1.0
        )
    y = y - (math.erf(y) - x) / (2.0 / math.sqrt(math.pi) * math.exp(-y * y))
    y = y - (math.erf(y) - x) / (2.0 / math.sqrt(math.pi) * math.exp(-y * y))
    return y


HELPER_FUNCTIONS = (_sx_sign, _sx_if_else_zero, _sx_fmin, _sx_fmax, _sx_remainder, _sx_erfinv)
HELPER_SOURCES: dict[str, str] = {f.__name__: inspect.getsource(f) for f in HELPER_FUNCTIONS}
_JITTED: dict[str, Any] = {}
#: Fingerprint of the helpers' source, written into every generated source (whose compiled
#: code embeds the helpers), so that a cache keyed by the source text sees helper changes.
HELPERS_FINGERPRINT = hashlib.sha256("".join(HELPER_SOURCES.values()).encode()).hexdigest()[:16]


def jit_helper(name: str) -> Any:
    """The shared njit version of helper ``name`` (imported by the generated kernel modules)."""
    with _LOCK:
        jitted = _JITTED.get(name)
        if jitted is None:
            import numba

            jitted = numba.njit(**KERNEL_JIT_OPTIONS)(globals()[name])
            _JITTED[name] = jitted
        return jitted
