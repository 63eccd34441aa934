"""Numba kernels generated from CasADi SX Functions.

The optical forces of saddlectl are written once, as CasADi SX expressions. The stochastic
simulator needs them as compiled scalar kernels it can call per particle from inside numba
code (for instance in a ``numba.prange`` loop over particles). This module translates the
algorithm of an SX :class:`casadi.Function` -- its list of scalar instructions -- into
straight-line Python source, compiles it with :func:`numba.njit` and caches the result in
memory and on disk.

Calling convention of a generated kernel ``name(in_0, ..., in_{n-1}, out_0, ..., out_{m-1})``:

* ``in_i`` is a 1-D float64 array holding input ``i`` densely, in column-major order (as
  ``casadi.DM(value).full().ravel(order="F")``), of length ``func.numel_in(i)``;
* ``out_j`` is a preallocated 1-D float64 array of length ``func.numel_out(j)``; the kernel
  writes every entry of it, structurally zero entries included (as ``0.0``);
* the kernel returns ``None``; outputs must not alias inputs; lengths are not checked.

:func:`staged_source` translates the same instructions split by how often the inputs they depend
on change (loop-invariant hoisting for callers that evaluate a function in nested loops, such as
the simulator's stepper: parameters, then the saddle angle, then the particle state).

Arithmetic follows IEEE 754 like CasADi's own virtual machine (``error_model="numpy"``:
``1.0 / 0.0`` gives ``inf`` rather than raising), and no fast-math reassociation is allowed,
so the kernels reproduce ``func(...)`` to rounding.
"""

from __future__ import annotations

import hashlib
import keyword
import math
import re
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import casadi
import numpy as np

from saddlectl.errors import ConfigError, SolverError
from saddlectl.symbolic.kernel_cache import kernel_cache_dir, load_generated_module
from saddlectl.symbolic.sx_helpers import HELPER_SOURCES, HELPERS_FINGERPRINT, KERNEL_JIT_OPTIONS

__all__ = [
    "CODEGEN_VERSION",
    "BatchEvaluator",
    "StagedSource",
    "kernel_cache_dir",
    "numba_kernel",
    "numba_source",
    "staged_source",
    "vectorized",
]

#: Version of the code generator; part of the cache key of every generated kernel file.
CODEGEN_VERSION = "saddlectl-numba-codegen-3"

_LOCK = threading.RLock()

_OP_NAMES: dict[int, str] = {
    int(getattr(casadi, attr)): attr for attr in dir(casadi) if attr.startswith("OP_")
}


def _op(name: str) -> int:
    return int(getattr(casadi, name))


# Python expression of every supported scalar operation, by number of operands. The operands
# are always plain local names (``w3``), so no parenthesisation is needed around them.
_UNARY: dict[int, str] = {
    _op("OP_ASSIGN"): "{0}",
    _op("OP_NEG"): "-{0}",
    _op("OP_EXP"): "math.exp({0})",
    _op("OP_LOG"): "math.log({0})",
    _op("OP_SQRT"): "math.sqrt({0})",
    _op("OP_SQ"): "{0} * {0}",
    _op("OP_TWICE"): "{0} + {0}",
    _op("OP_SIN"): "math.sin({0})",
    _op("OP_COS"): "math.cos({0})",
    _op("OP_TAN"): "math.tan({0})",
    _op("OP_ASIN"): "math.asin({0})",
    _op("OP_ACOS"): "math.acos({0})",
    _op("OP_ATAN"): "math.atan({0})",
    _op("OP_NOT"): "({0} == 0.0) * 1.0",
    _op("OP_FLOOR"): "np.floor({0})",
    _op("OP_CEIL"): "np.ceil({0})",
    _op("OP_FABS"): "math.fabs({0})",
    _op("OP_SIGN"): "_sx_sign({0})",
    _op("OP_ERF"): "math.erf({0})",
    _op("OP_INV"): "1.0 / {0}",
    _op("OP_SINH"): "math.sinh({0})",
    _op("OP_COSH"): "math.cosh({0})",
    _op("OP_TANH"): "math.tanh({0})",
    _op("OP_ASINH"): "math.asinh({0})",
    _op("OP_ACOSH"): "math.acosh({0})",
    _op("OP_ATANH"): "math.atanh({0})",
    _op("OP_LOG1P"): "math.log1p({0})",
    _op("OP_EXPM1"): "math.expm1({0})",
    _op("OP_ERFINV"): "_sx_erfinv({0})",
}

_BINARY: dict[int, str] = {
    _op("OP_ADD"): "{0} + {1}",
    _op("OP_SUB"): "{0} - {1}",
    _op("OP_MUL"): "{0} * {1}",
    _op("OP_DIV"): "{0} / {1}",
    _op("OP_POW"): "math.pow({0}, {1})",
    _op("OP_CONSTPOW"): "math.pow({0}, {1})",
    _op("OP_LT"): "({0} < {1}) * 1.0",
    _op("OP_LE"): "({0} <= {1}) * 1.0",
    _op("OP_EQ"): "({0} == {1}) * 1.0",
    _op("OP_NE"): "({0} != {1}) * 1.0",
    # C truthiness: any nonzero value, nan included, is true. Non-short-circuit & and |.
    _op("OP_AND"): "(({0} != 0.0) & ({1} != 0.0)) * 1.0",
    _op("OP_OR"): "(({0} != 0.0) | ({1} != 0.0)) * 1.0",
    _op("OP_FMOD"): "np.fmod({0}, {1})",
    _op("OP_COPYSIGN"): "math.copysign({0}, {1})",
    _op("OP_IF_ELSE_ZERO"): "_sx_if_else_zero({0}, {1})",
    _op("OP_FMIN"): "_sx_fmin({0}, {1})",
    _op("OP_FMAX"): "_sx_fmax({0}, {1})",
    _op("OP_ATAN2"): "math.atan2({0}, {1})",
    _op("OP_HYPOT"): "math.hypot({0}, {1})",
    _op("OP_REMAINDER"): "_sx_remainder({0}, {1})",
}

_RESERVED_NAME = re.compile(
    r"^(in_\d+|out_\d+|w\d+|math|np|_numba|_n|_row|_sx_\w*|jit_helper"
    r"|KERNEL|BATCH|SERIAL|FUNCTION)$"
)

_MAX_ZERO_STORES = 16  # above this many structural zeros in an output, fill it with a slice

_CONST_OP = _op("OP_CONST")
_INPUT_OP = _op("OP_INPUT")
_OUTPUT_OP = _op("OP_OUTPUT")
_PARAMETER_OP = _op("OP_PARAMETER")
_CALL_OP = _op("OP_CALL")


def _op_name(op: int) -> str:
    return _OP_NAMES.get(op, f"operation #{op}")


def _float_literal(value: float) -> str:
    """Python literal of a float that round-trips exactly (``repr``), inf and nan included."""
    value = float(value)
    if math.isnan(value):
        return "math.nan"
    if math.isinf(value):
        return "math.inf" if value > 0 else "-math.inf"
    return repr(value)


def _as_sx_function(func: casadi.Function) -> casadi.Function:
    """Return ``func`` itself if it is an SX Function, else its SX expansion."""
    if not isinstance(func, casadi.Function):
        raise SolverError(f"expected a casadi.Function, got {type(func).__name__}")
    if func.is_a("SXFunction"):
        sx = func
    else:
        try:
            sx = func.expand()
        except RuntimeError as err:
            raise SolverError(
                f"CasADi Function {func.name()!r} is a {func.class_name()} that cannot be "
                f"expanded to an SX Function (numba code generation needs scalar instructions): "
                f"{str(err).strip().splitlines()[-1]}"
            ) from err
        if not sx.is_a("SXFunction"):
            raise SolverError(
                f"expanding CasADi Function {func.name()!r} ({func.class_name()}) gave a "
                f"{sx.class_name()}, not an SX Function"
            )
    if sx.has_free():
        free = ", ".join(str(v) for v in sx.free_sx())
        raise SolverError(
            f"CasADi Function {func.name()!r} has free variables ({free}); make them inputs"
        )
    return sx


def _default_name(func: casadi.Function) -> str:
    name = re.sub(r"\W", "_", func.name())
    if not name or name[0].isdigit() or keyword.iskeyword(name) or _RESERVED_NAME.match(name):
        name = "k_" + name
    return name


def _check_name(name: str) -> str:
    if (
        not isinstance(name, str)
        or not name.isidentifier()
        or keyword.iskeyword(name)
        or _RESERVED_NAME.match(name)
    ):
        raise ConfigError(
            f"kernel name {name!r} is not usable: expected a Python identifier that is not a "
            f"keyword nor one of the generated names (in_<i>, out_<j>, w<k>, math, np, _sx_*)"
        )
    return name


def _operation(sx: casadi.Function, k: int, op: int, operands: list[str]) -> str:
    """Python expression of instruction ``k`` (a unary or binary operation) on ``operands``."""
    if op in _UNARY and len(operands) == 1:
        return _UNARY[op].format(*operands)
    if op in _BINARY and len(operands) == 2:
        return _BINARY[op].format(*operands)
    if op == _PARAMETER_OP:
        raise SolverError(
            f"CasADi Function {sx.name()!r}: instruction {k} is OP_PARAMETER (a free "
            f"variable); make it an input"
        )
    if op == _CALL_OP:
        raise SolverError(
            f"CasADi Function {sx.name()!r}: instruction {k} is OP_CALL (an embedded "
            f"Function call), which numba code generation does not support; build the "
            f"expression without 'never_inline' so that the call is inlined into the SX graph"
        )
    raise SolverError(
        f"CasADi Function {sx.name()!r}: instruction {k} is {_op_name(op)} with "
        f"{len(operands)} operand(s), which numba code generation does not support"
    )


def numba_source(func: casadi.Function, name: str | None = None) -> str:
    """Translate the algorithm of a CasADi SX Function into numba-compatible Python source.

    Parameters
    ----------
    func : casadi.Function
        The function to translate. An SX Function is used as is; any other Function (an MX
        Function, typically) is expanded with ``func.expand()`` first.
    name : str, optional
        Name of the generated Python function; defaults to ``func.name()`` made an identifier.

    Returns
    -------
    str
        Source of a module that imports ``math``, ``numpy as np`` and, if some operations
        need them, the shared njit helper functions of this module (``_sx_sign``,
        ``_sx_fmin``, ``_sx_erfinv``, ...), and defines the undecorated function
        ``name(in_0, ..., in_{n-1}, out_0, ..., out_{m-1})``. That function reads input ``i``
        from the 1-D float64 array ``in_i`` (the input's dense column-major flattening, of
        length ``func.numel_in(i)``) and writes output ``j`` densely, column-major, into the
        preallocated 1-D float64 array ``out_j`` (``0.0`` where the output is structurally
        zero). Its body is straight-line scalar code on local variables ``w0``, ``w1``, ...,
        one statement per CasADi instruction (the ``w`` numbers are CasADi's work-vector
        slots, reused as CasADi reuses them). Executed as is, it is plain (slow) Python;
        decorated with :func:`numba.njit` (``error_model="numpy"`` for IEEE division by zero)
        it is a kernel -- :func:`numba_kernel` does that and caches the result.

    Raises
    ------
    SolverError
        If ``func`` cannot be expanded to SX, has free variables, or contains an operation
        with no scalar translation (an embedded call, ``printme``, ...); the message names
        the operation.
    ConfigError
        If ``name`` is not a usable identifier.

    Notes
    -----
    Constants are printed with ``repr(float)`` and so round-trip exactly. Operations follow
    CasADi's scalar semantics (``casadi/core/calculus.hpp``): comparisons and logical
    operations give ``1.0``/``0.0`` with C truthiness (nan is true), ``sign(nan)`` is nan,
    ``fmin``/``fmax`` ignore a nan operand, ``erfinv`` uses CasADi's own approximation.
    """
    sx = _as_sx_function(func)
    name = _check_name(_default_name(sx) if name is None else name)
    n_in, n_out = sx.n_in(), sx.n_out()
    in_dense = [np.asarray(sx.sparsity_in(i).find(), dtype=np.int64) for i in range(n_in)]
    out_dense = [np.asarray(sx.sparsity_out(j).find(), dtype=np.int64) for j in range(n_out)]

    body: list[str] = []
    helpers: set[str] = set()
    written: list[set[int]] = [set() for _ in range(n_out)]
    for k in range(sx.n_instructions()):
        op = int(sx.instruction_id(k))
        # For OP_INPUT, instruction_input is [input index, nonzero] and instruction_output
        # [work slot]; for OP_OUTPUT, instruction_input is [work slot] and instruction_output
        # [output index, nonzero]; otherwise both list work slots.
        args = [int(a) for a in sx.instruction_input(k)]
        res = [int(r) for r in sx.instruction_output(k)]
        if op == _INPUT_OP:
            i, nz = args
            body.append(f"w{res[0]} = in_{i}[{int(in_dense[i][nz])}]")
        elif op == _OUTPUT_OP:
            j, nz = res
            pos = int(out_dense[j][nz])
            written[j].add(pos)
            body.append(f"out_{j}[{pos}] = w{args[0]}")
        elif op == _CONST_OP:
            body.append(f"w{res[0]} = {_float_literal(sx.instruction_constant(k))}")
        else:
            expr = _operation(sx, k, op, [f"w{a}" for a in args])
            helpers.update(h for h in HELPER_SOURCES if h in expr)
            body.append(f"w{res[0]} = {expr}")
    # Structural zeros: one store each if they are few, else a slice fill before the body
    # (outputs do not alias inputs), so that compile time does not grow with numel.
    prologue: list[str] = []
    for j in range(n_out):
        zeros = [pos for pos in range(sx.numel_out(j)) if pos not in written[j]]
        if len(zeros) > _MAX_ZERO_STORES:
            prologue.append(f"out_{j}[:] = 0.0")
        else:
            body += [f"out_{j}[{pos}] = 0.0" for pos in zeros]
    body = prologue + body
    if not body:
        body.append("pass")

    params = [f"in_{i}" for i in range(n_in)] + [f"out_{j}" for j in range(n_out)]
    lines = [
        f"# Generated by saddlectl.symbolic.numba_codegen ({CODEGEN_VERSION}) from the CasADi",
        f"# Function {sx.name()!r}: {sx.n_instructions()} instructions, {sx.sz_w()} work slots;",
        f"# helpers {HELPERS_FINGERPRINT}.",
    ]
    for i in range(n_in):
        lines.append(
            f"# in_{i}: {sx.name_in(i)!r}, {sx.size1_in(i)}x{sx.size2_in(i)} dense column-major "
            f"({sx.numel_in(i)} entries, {sx.nnz_in(i)} structural nonzeros)"
        )
    for j in range(n_out):
        lines.append(
            f"# out_{j}: {sx.name_out(j)!r}, {sx.size1_out(j)}x{sx.size2_out(j)} dense "
            f"column-major ({sx.numel_out(j)} entries, {sx.nnz_out(j)} structural nonzeros)"
        )
    lines += ["import math", "", "import numpy as np", ""]
    if helpers:
        lines += ["from saddlectl.symbolic.sx_helpers import jit_helper", ""]
        lines += [f"{h} = jit_helper({h!r})" for h in sorted(helpers)]
    lines += ["", "", f"def {name}({', '.join(params)}):"]
    lines += [f"    {stmt}" for stmt in body]
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class StagedSource:
    """Straight-line code of an SX Function split by how often its inputs change.

    Made by :func:`staged_source`. Stage ``k`` computes the instructions whose operands depend on
    the inputs of stages ``0..k`` only (constants count as stage 0), so that a caller can hoist
    stage 0 out of every loop, stage 1 out of the inner loops, and so on.

    Attributes
    ----------
    loads : tuple of tuple of str
        Per stage, the statements ``h<j>_<index> = <hoisted[j] entry>`` that load the values
        of earlier stages ``j`` it uses (run them before its body, possibly outside a loop the
        body is in).
    bodies : tuple of tuple of str
        Python statements of each stage (no indentation), in CasADi's instruction order. Stage
        ``k`` reads input ``i`` of its own as ``inputs[i].format(nz)``, the hoisted values as
        the locals ``h<j>_<index>`` of its loads and (the last stage only) writes output ``j``
        as ``outputs[j].format(position)``; stage ``k < last`` writes the values it passes on
        as ``hoisted[k].format(index)``. Other locals are ``w<slot>``. Never empty.
    n_hoisted : tuple of int
        Number of values each stage but the last passes on (the length of its hoisted array).
    helpers : tuple of str
        Helper functions the statements call (``_sx_sign``, ...), to bind with
        :func:`jit_helper`.
    n_instructions : tuple of int
        Arithmetic instructions (not counting input, output and constant loads) in each stage.
    """

    loads: tuple[tuple[str, ...], ...]
    bodies: tuple[tuple[str, ...], ...]
    n_hoisted: tuple[int, ...]
    helpers: tuple[str, ...]
    n_instructions: tuple[int, ...]


def _safe_reciprocal(value: float) -> bool:
    """Whether ``x / value`` may become ``x * (1 / value)``: 1 / value finite and normal."""
    return value != 0.0 and math.isfinite(value) and 2.2250738585072014e-308 < abs(1.0 / value) < math.inf


def staged_source(
    func: casadi.Function,
    stages: Sequence[Sequence[int]],
    inputs: Sequence[str],
    hoisted: Sequence[str],
    outputs: Sequence[str],
    *,
    reciprocals: bool = False,
) -> StagedSource:
    """Translate an SX Function into per-stage straight-line code (loop-invariant hoisting).

    Parameters
    ----------
    func : casadi.Function
        The function (SX, or expandable to SX).
    stages : sequence of sequence of int
        Input indices of each stage, from the slowest-changing (stage 0) to the fastest (last
        stage); every input appears exactly once.
    inputs : sequence of str
        Per input ``i``, a format string of its nonzero entry ``nz`` in the dense column-major
        order, e.g. ``"state[{}]"`` or ``"theta"`` for a scalar local.
    hoisted : sequence of str
        Per stage but the last, a format string of an entry of the array of values it passes on,
        e.g. ``"hp[{}]"`` or ``"ht[n, i, {}]"``.
    outputs : sequence of str
        Per output ``j``, a format string of its dense column-major entry (written by the last
        stage, structural zeros included).
    reciprocals : bool, default False
        Replace a division ``a / b`` by ``a * (1 / b)`` where that saves divisions: if ``b`` comes
        from an earlier stage (its reciprocal is computed there, once), is a constant (the
        reciprocal is a literal) or divides several values of its own stage (the reciprocal is
        computed once, into a local ``rcp<instruction>``). The result may then differ from
        CasADi's ``a / b`` by the rounding of the reciprocal (relative 1.1e-16).

    Returns
    -------
    StagedSource

    Notes
    -----
    Every instruction is translated exactly as by :func:`numba_source`; the stages only decide
    where it runs, so the staged code computes the same numbers as the one-piece kernel (unless
    ``reciprocals`` is set).
    """
    sx = _as_sx_function(func)
    n_in, n_out, n_stages = sx.n_in(), sx.n_out(), len(stages)
    stage_of = {}
    for s, members in enumerate(stages):
        for i in members:
            if i in stage_of or not 0 <= i < n_in:
                raise ConfigError(f"stages: input {i} is repeated or out of range")
            stage_of[i] = s
    if len(stage_of) != n_in or len(inputs) != n_in or len(outputs) != n_out:
        raise ConfigError("stages, inputs and outputs must cover every input and output once")
    if len(hoisted) != n_stages - 1:
        raise ConfigError("hoisted: one format string per stage but the last")
    in_dense = [np.asarray(sx.sparsity_in(i).find(), dtype=np.int64) for i in range(n_in)]
    out_dense = [np.asarray(sx.sparsity_out(j).find(), dtype=np.int64) for j in range(n_out)]

    last = n_stages - 1
    # pass 1: the stage of every instruction (-1: a constant), and the values that cross stages
    program = []
    stage_at: list[int] = []
    producer: dict[int, int] = {}  # work slot -> instruction that last wrote it
    crossing: dict[int, None] = {}  # instructions whose value a later stage reads (ordered)
    inverted: dict[int, None] = {}  # instructions whose reciprocal a later stage reads
    divisions: dict[int, int] = {}  # same-stage divisor -> number of divisions by it
    div_op = _op("OP_DIV")
    for k in range(sx.n_instructions()):
        op = int(sx.instruction_id(k))
        args = [int(a) for a in sx.instruction_input(k)]
        res = [int(r) for r in sx.instruction_output(k)]
        if op == _INPUT_OP:
            s = stage_of[args[0]]
            reads: list[int] = []
        elif op == _OUTPUT_OP:
            s, reads = last, [producer[args[0]]]
        elif op == _CONST_OP:
            s, reads = -1, []
        else:
            reads = [producer[a] for a in args]
            s = max([stage_at[p] for p in reads] + [0])
        for pos, p in enumerate(reads):
            if stage_at[p] not in (-1, s):
                if reciprocals and op == div_op and pos == 1:
                    inverted[p] = None
                else:
                    crossing[p] = None
        if reciprocals and op == div_op and stage_at[reads[1]] == s:
            divisions[reads[1]] = divisions.get(reads[1], 0) + 1
        program.append((op, args, res, reads))
        stage_at.append(s)
        if op != _OUTPUT_OP:
            producer[res[0]] = k

    # pass 2: the statements
    index: dict[int, int] = {}
    inverse_index: dict[int, int] = {}
    n_hoisted = [0] * last
    for p in crossing:
        index[p] = n_hoisted[stage_at[p]]
        n_hoisted[stage_at[p]] += 1
    for p in inverted:
        inverse_index[p] = n_hoisted[stage_at[p]]
        n_hoisted[stage_at[p]] += 1
    local_inverse = {p for p, count in divisions.items() if count > 1}
    bodies: list[list[str]] = [[] for _ in range(n_stages)]
    loads: list[dict[tuple[int, int], str]] = [{} for _ in range(n_stages)]
    counts = [0] * n_stages
    helpers: set[str] = set()
    written: list[set[int]] = [set() for _ in range(n_out)]

    def operand(slot: int, p: int, s: int, inverse: bool = False) -> str:
        if stage_at[p] in (-1, s):
            return f"w{slot}"
        idx = (inverse_index if inverse else index)[p]
        name = f"h{stage_at[p]}_{idx}"
        loads[s].setdefault((stage_at[p], idx), f"{name} = " + hoisted[stage_at[p]].format(idx))
        return name

    for k, (op, args, res, reads) in enumerate(program):
        s = stage_at[k]
        if op == _INPUT_OP:
            i, nz = args
            stmt = f"w{res[0]} = " + inputs[i].format(int(in_dense[i][nz]))
        elif op == _OUTPUT_OP:
            j, nz = res
            pos = int(out_dense[j][nz])
            written[j].add(pos)
            stmt = outputs[j].format(pos) + " = " + operand(args[0], reads[0], s)
        elif op == _CONST_OP:
            stmt = f"w{res[0]} = {_float_literal(sx.instruction_constant(k))}"
        elif op == div_op and reads[1] in inverse_index and stage_at[reads[1]] != s:
            stmt = (f"w{res[0]} = {operand(args[0], reads[0], s)} * "
                    f"{operand(args[1], reads[1], s, inverse=True)}")
            counts[s] += 1
        elif op == div_op and reads[1] in local_inverse and stage_at[reads[1]] == s:
            stmt = f"w{res[0]} = {operand(args[0], reads[0], s)} * rcp{reads[1]}"
            counts[s] += 1
        elif (op == div_op and reciprocals and stage_at[reads[1]] == -1
              and _safe_reciprocal(sx.instruction_constant(reads[1]))):
            inverse = _float_literal(1.0 / sx.instruction_constant(reads[1]))
            stmt = f"w{res[0]} = {operand(args[0], reads[0], s)} * {inverse}"
            counts[s] += 1
        else:
            expr = _operation(sx, k, op, [operand(a, p, s) for a, p in zip(args, reads, strict=True)])
            helpers.update(h for h in HELPER_SOURCES if h in expr)
            stmt = f"w{res[0]} = {expr}"
            counts[s] += 1
        if s == -1:  # constants go to every stage (unused ones cost nothing)
            for body in bodies:
                body.append(stmt)
            continue
        bodies[s].append(stmt)
        if k in crossing:
            bodies[s].append(hoisted[s].format(index[k]) + f" = w{res[0]}")
        if k in inverse_index:
            bodies[s].append(hoisted[s].format(inverse_index[k]) + f" = 1.0 / w{res[0]}")
        if k in local_inverse:
            bodies[s].append(f"rcp{k} = 1.0 / w{res[0]}")
    for j in range(n_out):
        bodies[last] += [outputs[j].format(pos) + " = 0.0"
                         for pos in range(sx.numel_out(j)) if pos not in written[j]]
    return StagedSource(
        loads=tuple(tuple(loads[s].values()) for s in range(n_stages)),
        bodies=tuple(tuple(bodies[s]) or ("pass",) for s in range(n_stages)),
        n_hoisted=tuple(n_hoisted),
        helpers=tuple(sorted(helpers)),
        n_instructions=tuple(counts),
    )


# ---------------------------------------------------------------------------------------------
# Compilation and caching
# ---------------------------------------------------------------------------------------------


_MODULES: dict[str, Any] = {}


def _module_footer(name: str, n_in: int, n_out: int, inline: bool) -> str:
    opts = ", ".join(f"{k}={v!r}" for k, v in KERNEL_JIT_OPTIONS.items())
    kernel_opts = opts + (", inline='always'" if inline else "")
    ins = [f"in_{i}" for i in range(n_in)]
    outs = [f"out_{j}" for j in range(n_out)]
    rows = ", ".join(f"{a}[_row]" for a in ins + outs)
    params = ", ".join(["_n", *ins, *outs])
    lines = [
        "",
        "",
        "# --- compilation (appended by numba_kernel) ---",
        "import numba as _numba",
        "",
    ]
    lines += [
        f"{name} = _numba.njit({kernel_opts})({name})",
        "",
        "",
        f"@_numba.njit({opts}, parallel=True)",
        f"def {name}__batch({params}):",
        "    for _row in _numba.prange(_n):",
        f"        {name}({rows})",
        "",
        "",
        f"@_numba.njit({opts})",
        f"def {name}__serial({params}):",
        "    for _row in range(_n):",
        f"        {name}({rows})",
        "",
        "",
        f"KERNEL = {name}",
        f"BATCH = {name}__batch",
        f"SERIAL = {name}__serial",
        "",
    ]
    return "\n".join(lines)


def _cache_key(func: casadi.Function, name: str | None, inline: bool) -> str:
    digest = hashlib.sha256()
    digest.update(CODEGEN_VERSION.encode())
    digest.update(HELPERS_FINGERPRINT.encode())  # kernels embed the helpers' code
    digest.update(b"\0" + repr((name, bool(inline))).encode() + b"\0")
    try:
        payload = func.serialize()
    except RuntimeError:  # e.g. an MX Function embedding a non-serializable callback
        payload = "source:" + numba_source(func, name)
    digest.update(payload.encode())
    return digest.hexdigest()[:40]


def _kernel_module(func: casadi.Function, name: str | None, inline: bool = False) -> Any:
    """The imported generated module of ``func`` (in-process cache, then disk, then codegen)."""
    if name is not None:
        _check_name(name)
    if not isinstance(func, casadi.Function):
        raise SolverError(f"expected a casadi.Function, got {type(func).__name__}")
    key = _cache_key(func, name, inline)
    with _LOCK:
        module = _MODULES.get(key)
        if module is not None:
            return module
        sx = _as_sx_function(func)
        kname = _default_name(sx) if name is None else name
        source = numba_source(sx, kname)
        text = source + _module_footer(kname, sx.n_in(), sx.n_out(), inline)
        module = load_generated_module(f"_saddlectl_kernel_{key}", text, what=f"kernel {kname!r}")
        module.FUNCTION = sx
        _MODULES[key] = module
        return module


def numba_kernel(
    func: casadi.Function, name: str | None = None, *, inline: bool = False
) -> Callable[..., None]:
    """Compile a CasADi SX Function into a numba kernel, with in-process and on-disk caching.

    Parameters
    ----------
    func : casadi.Function
        The function (SX, or expandable to SX) to compile; see :func:`numba_source`.
    name : str, optional
        Name of the generated function (default: ``func.name()`` made an identifier).
    inline : bool, default False
        Compile with ``inline="always"``: numba then inlines the kernel's IR into every njit
        caller. Callers compile much more slowly (about 10x for an RK4 step calling a
        363-instruction kernel 4 times) for a speed-up within measurement noise, hence off by
        default.

    Returns
    -------
    numba.core.registry.CPUDispatcher
        ``kernel(in_0, ..., in_{n-1}, out_0, ..., out_{m-1})``, compiled with
        ``numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)``. It
        reads dense column-major 1-D float64 inputs and fills preallocated dense column-major
        1-D float64 outputs (see :func:`numba_source`); it does not check lengths and its
        outputs must not alias its inputs. It is callable from Python and from other
        ``njit`` code, e.g. in a ``numba.prange`` loop over particles. Compilation is lazy
        (at the first call with given argument types) and cached by numba on disk.

    Raises
    ------
    SolverError
        If the function cannot be translated (see :func:`numba_source`).
    ConfigError
        If ``name`` is not a usable identifier.

    Notes
    -----
    The generated module (source of :func:`numba_source` plus the ``njit`` decorations) is
    written to ``kernel_cache_dir() / "_saddlectl_kernel_<hash>.py"``, the hash covering
    :data:`CODEGEN_VERSION`, ``name`` and ``func.serialize()``, and imported from there, so that
    numba's ``cache=True`` can reuse machine code across processes (numba stores it in the
    ``__pycache__`` folder next to that file). The file is written only when missing or
    different, through a temporary file and :func:`os.replace`, so concurrent processes are
    safe. A second call with an equal function returns the same dispatcher from an in-process
    dictionary. If the cache directory is not writable, a :class:`RuntimeWarning` is issued
    and the kernel is compiled without on-disk caching.
    """
    return _kernel_module(func, name, inline).KERNEL


class BatchEvaluator:
    """Evaluate a generated kernel over a batch of independent points (rows).

    Created by :func:`vectorized`.

    Attributes
    ----------
    function : casadi.Function
        The SX function that was translated.
    kernel : numba.core.registry.CPUDispatcher
        The per-evaluation kernel (see :func:`numba_kernel`).
    parallel : bool
        Whether rows are distributed over threads with ``numba.prange``.
    """

    def __init__(self, module: Any, parallel: bool) -> None:
        self._module = module
        self.function: casadi.Function = module.FUNCTION
        self.kernel = module.KERNEL
        self.parallel = bool(parallel)
        self._loop = module.BATCH if parallel else module.SERIAL
        self._numel_in = [int(self.function.numel_in(i)) for i in range(self.function.n_in())]
        self._numel_out = [int(self.function.numel_out(j)) for j in range(self.function.n_out())]

    def __call__(self, *inputs: Any, n: int | None = None) -> tuple[np.ndarray, ...]:
        """Evaluate the function on every row.

        Parameters
        ----------
        *inputs : array_like
            One per function input: either an ``(N, numel_in(i))`` array (row ``r`` is the
            dense column-major flattening of input ``i`` at point ``r``) or a 1-D array of
            ``numel_in(i)`` entries (or a scalar, for a 1x1 input) shared by all rows.
        n : int, optional
            Number of rows; needed only if no input is 2-D (default then 1).

        Returns
        -------
        tuple of numpy.ndarray
            One ``(N, numel_out(j))`` float64 array per output, rows as for the inputs. An
            output of shape ``(n1, n2)`` at point ``r`` is ``out[r].reshape(n1, n2,
            order="F")``.

        Raises
        ------
        ConfigError
            On a wrong number of inputs or an input of the wrong shape.
        """
        fname = self.function.name()
        if len(inputs) != len(self._numel_in):
            raise ConfigError(f"{fname}: expected {len(self._numel_in)} inputs, got {len(inputs)}")
        arrays = [np.asarray(a, dtype=np.float64) for a in inputs]
        rows = {a.shape[0] for a in arrays if a.ndim == 2}
        if n is not None:
            rows.add(int(n))
        if len(rows) > 1:
            raise ConfigError(f"{fname}: inputs have different numbers of rows {sorted(rows)}")
        nrow = rows.pop() if rows else 1
        batch_in = []
        for i, (a, numel) in enumerate(zip(arrays, self._numel_in, strict=True)):
            if a.ndim == 2 and a.shape[1] == numel:
                batch_in.append(np.ascontiguousarray(a))
            elif a.ndim <= 1 and a.size == numel:
                batch_in.append(np.ascontiguousarray(np.broadcast_to(a.ravel(), (nrow, numel))))
            else:
                raise ConfigError(
                    f"{fname}: input {i} ({self.function.name_in(i)!r}) has shape {a.shape}; "
                    f"expected ({nrow}, {numel}) or ({numel},)"
                )
        outs = tuple(np.empty((nrow, numel)) for numel in self._numel_out)
        self._loop(nrow, *batch_in, *outs)
        return outs


def vectorized(
    func: casadi.Function, name: str | None = None, *, parallel: bool = True
) -> BatchEvaluator:
    """Batch evaluator of the numba kernel of ``func`` (rows = independent evaluations).

    Parameters
    ----------
    func : casadi.Function
        The function to compile (see :func:`numba_kernel`).
    name : str, optional
        Name of the generated kernel.
    parallel : bool, default True
        Distribute rows over numba's threads (``numba.prange``); with ``False`` a serial
        loop is used (shorter to compile, no thread pool).

    Returns
    -------
    BatchEvaluator
        ``evaluator(*inputs) -> tuple of (N, numel_out(j)) arrays``.

    Examples
    --------
    >>> import casadi, numpy as np
    >>> x = casadi.SX.sym("x", 2)
    >>> f = casadi.Function("f", [x], [casadi.sin(x[0]) * x[1]])
    >>> (y,) = vectorized(f)(np.array([[0.0, 1.0], [np.pi / 2, 3.0]]))
    >>> y.ravel().tolist()
    [0.0, 3.0]
    """
    return BatchEvaluator(_kernel_module(func, name), parallel)
