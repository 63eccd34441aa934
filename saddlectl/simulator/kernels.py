"""Compiled ensemble steppers generated from a CasADi plant function.

The plant's right-hand side ``f(s, theta, force) -> ds/dt`` (a CasADi SX Function; for the
simulator's plants its parametric form ``(s, theta, force, p)`` with every number of the setup in
``p``, see :class:`~saddlectl.simulator.plant.PlantFunction`) is translated to numba source by
:func:`saddlectl.symbolic.numba_codegen.staged_source`, split by what each instruction depends on:
the parameters (evaluated once per chunk), the saddle angle (once per step and stage, shared by all
particles) and the particle's state. This module appends a stochastic Runge–Kutta stepper for
additive noise that advances the particles as one block per thread in structure-of-arrays layout,
so that LLVM vectorises the right-hand side over particles, and caches the compiled module on
disk, keyed by a hash of the generated text. That text holds no number of the setup, so one
compiled stepper serves every setup with the same plant kind, mode indices and scattering switch.

Layout and speed (see ``benchmarks/bench_simulator.py``): the right-hand side loops over the
particles of a block; exp is the only transcendental function left per particle (the field is
factored so that trigonometric functions depend on theta alone), and it is not vectorised (no
SVML), so LLVM calls it per lane; divisions by hoisted values are multiplications by their
hoisted reciprocals. Fast-math stays off: results are IEEE operations in a fixed order, the same
for any thread count, block split or vector width.

Integrator: Rößler's SRA schemes for additive noise (A. Rößler, SIAM J. Numer. Anal. 48, 922
(2010)), here for dv = a(t, r, v) dt + b dW with a constant diffusion b per axis:

    H_i = X_n + h sum_j A0_ij a(t_n + c0_j h, H_j) + B0_i b chi,   chi = (dW + dZ / sqrt 3) / 2
    X_{n+1} = X_n + h sum_i alpha_i a(t_n + c0_i h, H_i) + b dW

with dW, dZ independent N(0, h) (chi = I_(1,0) / h). SRA1 (2 stages) has strong order 1.5 and weak
order 2; SRA3 (3 stages, deterministic part Kutta's third-order method) strong order 1.5; its
weak order for additive noise is 3 in Rößler's analysis, but on the linear test problem of
``tests/test_simulate_integrator.py`` the second moments converge at order 2 (with a ten times
smaller constant than SRA1), which is what :attr:`Tableau.weak_order` records.

``run_chunk(..., noise)`` replays given standard normals instead, shape (n_steps, particles, 2, 3)
holding (dW / sqrt h, sqrt 3 (2 chi / sqrt h - dW / sqrt h)) per axis, so that one Brownian path can
be integrated at several step sizes (convergence tests); an empty array selects the internal
generator.

Random numbers: a xoroshiro128++ generator per particle (state seeded from a spawned
:class:`numpy.random.SeedSequence`), normals by Marsaglia & Tsang's ziggurat (numpy's 256-layer,
52-bit variant; the fast path for all particles at once, the 0.7 % rejected draws finished from
the same particle's stream). The streams do not depend on the thread count or on how particles
are split into blocks, so a seed gives the same trajectories for any number of threads.
"""

from __future__ import annotations

import concurrent.futures
import hashlib
import threading
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from saddlectl.symbolic import numba_codegen
from saddlectl.symbolic.kernel_cache import load_generated_module


@dataclass(frozen=True)
class Tableau:
    """Coefficients of an SRA scheme with constant diffusion."""

    name: str
    c0: tuple[float, ...]
    a0: tuple[tuple[float, ...], ...]
    b0: tuple[float, ...]  # B0_i summed over j (constant diffusion)
    alpha: tuple[float, ...]
    strong_order: float
    weak_order: float


SRA1 = Tableau("sra1", (0.0, 0.75), ((0.0, 0.0), (0.75, 0.0)), (0.0, 1.5), (1 / 3, 2 / 3), 1.5, 2.0)
SRA3 = Tableau("sra3", (0.0, 1.0, 0.5), ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.25, 0.25, 0.0)),
               (0.0, 0.0, 1.5), (1 / 6, 1 / 6, 2 / 3), 1.5, 2.0)
TABLEAUS = {t.name: t for t in (SRA1, SRA3)}

STEPPER_VERSION = "saddlectl-sra-stepper-5"
NO_NOISE = np.empty((0, 0, 2, 3))


#: Fingerprint of the random-number module the steppers import (part of their text, so that
#: their on-disk cache sees a change of it).
RNG_FINGERPRINT = hashlib.sha256(
    (Path(__file__).with_name("rng.py")).read_bytes()).hexdigest()[:16]

#: Multiply by reciprocals computed once instead of dividing by hoisted, constant or repeated
#: divisors (``reciprocals`` of :func:`~saddlectl.symbolic.numba_codegen.staged_source`): 30 to 3
#: divisions per evaluation of the full plant, 1.3x faster; results differ from CasADi's own
#: evaluation by roundings of the reciprocals (relative 1e-16 per operation).
RECIPROCALS = True


_TEMPLATE = """

# --- ensemble stepper (appended by saddlectl.simulator.kernels, {version}) ---
import numba as _nb

_OPTS = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)

from saddlectl.simulator.rng import normals as _normals  # rng {rng}

_S = {stages}
_N0 = {n0}
_N1 = {n1}


@_nb.njit(**_OPTS)
def stage0(pp, hp):
    # the parameters' part of the right-hand side, once per Stepper
{body0}


@_nb.njit(**_OPTS)
def stage1(n_lo, n_hi, thetas, hp, ht):
    # the saddle angle's part of the right-hand side, per step and stage (all particles share it)
{loads1}
    for n in range(n_lo, n_hi):
        for i in range(_S):
            th = thetas[n, i]
            h1 = ht[n, i]
{body1}


@_nb.njit(**_OPTS)
def _particle_part(st, f, hp, h1, k):
    # the rest of the right-hand side for every lane of a block: a loop that LLVM vectorises
{loads2}
    for l in range(st.shape[1]):
{body2}


@_nb.njit(**_OPTS)
def blocks(lo, hi, states, alive, escape_step, step0, n_steps, h, hp, ht, forces, diffusion,
           rng, center, escape_r2, save_every, saved, save_index0, noise):
    # Particles lo..hi-1 as one block in structure-of-arrays layout (lane l = particle lo + l),
    # so that LLVM vectorises the loops over lanes; lanes are independent and every operation is
    # IEEE (no fast-math), so each particle's numbers do not depend on the block bounds or on
    # which thread runs it. Unused and escaped lanes sit at `center` and are not stored.
    nl = hi - lo
    external = noise.shape[0] > 0
    sqrt_h = math.sqrt(h)
    x = np.empty((6, nl))
    st = np.empty((6, nl))
    k = np.empty((_S, 6, nl))
    f = np.empty((3, nl))
    dw = np.zeros((3, nl))
    chi = np.zeros((3, nl))
    active = np.empty(nl, dtype=np.bool_)
    r0 = np.zeros(nl, dtype=np.uint64)
    r1 = np.zeros(nl, dtype=np.uint64)
    g = np.zeros((6, nl))
    raw = np.empty((6, nl), dtype=np.uint64)
    bad = np.empty(nl, dtype=np.uint64)
{coefficients}
    n_active = 0
    for l in range(nl):
        p = lo + l
        active[l] = alive[p]
        if active[l]:
            n_active += 1
            for q in range(6):
                x[q, l] = states[p, q]
            for a in range(3):
                f[a, l] = forces[p, a]
            r0[l] = rng[p, 0]
            r1[l] = rng[p, 1]
        else:
            for a in range(3):
                x[a, l] = center[a]
                x[3 + a, l] = 0.0
                f[a, l] = 0.0
    started = active.copy()
    for n in range(n_steps):
        if n_active == 0:
            break
        if external:
            for l in range(nl):
                if active[l]:
                    for a in range(3):
                        g[2 * a, l] = noise[n, lo + l, 0, a]
                        g[2 * a + 1, l] = noise[n, lo + l, 1, a]
        else:
            _normals(r0, r1, g, raw, bad)
        for a in range(3):
            for l in range(nl):
                dw[a, l] = g[2 * a, l] * sqrt_h
                chi[a, l] = 0.5 * (g[2 * a, l] + g[2 * a + 1, l] / math.sqrt(3.0)) * sqrt_h
{stages_code}
        step = step0 + n + 1
        for l in range(nl):
            if active[l]:
                r2 = 0.0
                for a in range(3):
                    d = x[a, l] - center[a]
                    r2 += d * d
                if not (r2 <= escape_r2):
                    active[l] = False
                    n_active -= 1
                    alive[lo + l] = False
                    escape_step[lo + l] = step
                    for a in range(3):
                        x[a, l] = center[a]
                        x[3 + a, l] = 0.0
        if step % save_every == 0:
            idx = step // save_every - save_index0
            if 0 <= idx < saved.shape[0]:
                for l in range(nl):
                    if active[l]:
                        for q in range(6):
                            saved[idx, lo + l, q] = x[q, l]
    for l in range(nl):
        if started[l]:
            rng[lo + l, 0] = r0[l]
            rng[lo + l, 1] = r1[l]
            if active[l]:
                for q in range(6):
                    states[lo + l, q] = x[q, l]
"""


def _indent(lines, depth: int) -> str:
    return "\n".join(" " * (4 * depth) + line for line in lines)


def _step_code(tableau: Tableau) -> tuple[list[str], list[str]]:
    """Per-call coefficient lines and the unrolled stages and update of one SRA step.

    The same operations, in the same order, as ``H_i = X + sum_j (h A0_ij) k_j + (B0_i b) chi``
    and ``X += h sum_i alpha_i k_i; V += b dW``, with the vanishing terms left out.
    """
    coefficients: list[str] = []
    lines: list[str] = []
    for i, row in enumerate(tableau.a0):
        terms = [j for j in range(i) if row[j] != 0.0]
        coefficients += [f"ha{i}{j} = h * {row[j]!r}" for j in terms]
        if tableau.b0[i] != 0.0:
            coefficients += [f"bd{i}{a} = {tableau.b0[i]!r} * diffusion[{a}]" for a in range(3)]
        lines.append("for l in range(nl):")
        for q in range(6):
            expr = f"x[{q}, l]" + "".join(f" + ha{i}{j} * k[{j}, {q}, l]" for j in terms)
            if tableau.b0[i] != 0.0 and q >= 3:
                expr += f" + bd{i}{q - 3} * chi[{q - 3}, l]"
            lines.append(f"    st[{q}, l] = {expr}")
        lines.append(f"_particle_part(st, f, hp, ht[n, {i}], k[{i}])")
    weights = [(i, a) for i, a in enumerate(tableau.alpha) if a != 0.0]
    lines.append("for l in range(nl):")
    for q in range(6):
        acc = " + ".join(f"{a!r} * k[{i}, {q}, l]" for i, a in weights)
        noise = f" + diffusion[{q - 3}] * dw[{q - 3}, l]" if q >= 3 else ""
        lines.append(f"    x[{q}, l] = (x[{q}, l] + h * ({acc})){noise}")
    return coefficients, lines


def _parametric(plant: ca.Function) -> tuple[ca.Function, np.ndarray]:
    """(s, theta, f, p) -> ds/dt and p: the plant's parametric form, or the plant with no p."""
    parametric = getattr(plant, "parametric", None)
    if parametric is not None:
        return parametric, np.asarray(plant.parameters, dtype=float)
    return plant, np.zeros(0)


def stepper_source(plant: ca.Function, tableau: Tableau) -> tuple[str, int, int]:
    """Source of the stepper module for ``plant``, and its hoisted-array lengths (stages 0, 1).

    ``plant`` is ``(s, theta, f) -> ds/dt``, or ``(s, theta, f, p) -> ds/dt`` with numbers ``p``
    (the ``parametric`` form of a :class:`~saddlectl.simulator.plant.PlantFunction`). Its
    instructions are split by :func:`~saddlectl.symbolic.numba_codegen.staged_source` into those
    of the parameters alone (``stage0``, once per :class:`Stepper`), of theta and the parameters
    (``stage1``, once per step and stage for all particles) and the rest (``_particle_part``,
    called by ``blocks``, the SRA steps of a block of particles).
    """
    func, _ = _parametric(plant)
    has_p = func.n_in() == 4
    staged = numba_codegen.staged_source(
        func, [[3] if has_p else [], [1], [0, 2]],
        ["st[{}, l]", "th", "f[{}, l]"] + (["pp[{}]"] if has_p else []),
        ["hp[{}]", "h1[{}]"], ["k[{}, l]"], reciprocals=RECIPROCALS)
    n0, n1 = (max(1, n) for n in staged.n_hoisted)
    head = (f"# Generated by saddlectl.simulator.kernels ({numba_codegen.CODEGEN_VERSION}; helpers "
            f"{numba_codegen.HELPERS_FINGERPRINT}).\nimport math\n\nimport numpy as np\n\n")
    if staged.helpers:
        head += "from saddlectl.symbolic.sx_helpers import jit_helper\n"
        head += "".join(f"{h} = jit_helper({h!r})\n" for h in staged.helpers)
    counts = ", ".join(str(c) for c in staged.n_instructions)
    head = (f"# Stepper of {func.name()!r}: {func.n_instructions()} instructions; per stage "
            f"(parameters, theta, particle): {counts}; hoisted {staged.n_hoisted}.\n" + head)
    coefficients, step_lines = _step_code(tableau)
    text = head + _TEMPLATE.format(
        coefficients=_indent(coefficients, 1), stages_code=_indent(step_lines, 2),
        version=f"{STEPPER_VERSION}, {tableau.name}", stages=len(tableau.c0), n0=n0, n1=n1,
        rng=RNG_FINGERPRINT, body0=_indent(staged.bodies[0], 1),
        loads1=_indent(staged.loads[1], 1), body1=_indent(staged.bodies[1], 3),
        loads2=_indent(staged.loads[2], 1), body2=_indent(staged.bodies[2], 2))
    return text, n0, n1


def _threads() -> int:
    """Worker threads: numba's setting (``numba.set_num_threads``, ``NUMBA_NUM_THREADS``)."""
    import numba

    return int(numba.get_num_threads())


_POOL: concurrent.futures.ThreadPoolExecutor | None = None
_POOL_SIZE = 0
_POOL_LOCK = threading.Lock()

#: Below this many particle-steps per call (about 0.2 ms of work) the stepper runs on one thread.
MIN_PARALLEL_WORK = 2000


def _run_split(func, n_items: int, args: tuple, threads: int) -> None:
    """``func(lo, hi, *args)`` over ``range(n_items)`` split into ``threads`` contiguous parts.

    The compiled functions release the GIL (``nogil``), so the parts run in parallel; they
    touch disjoint rows, so the result does not depend on the split.
    """
    global _POOL, _POOL_SIZE
    threads = max(1, min(threads, n_items))
    if threads == 1:
        func(0, n_items, *args)
        return
    with _POOL_LOCK:
        if _POOL is None or _POOL_SIZE < threads - 1:
            _POOL_SIZE = threads - 1
            _POOL = concurrent.futures.ThreadPoolExecutor(_POOL_SIZE, "saddlectl-stepper")
        pool = _POOL
    bounds = [n_items * t // threads for t in range(threads + 1)]
    futures = [pool.submit(func, bounds[t], bounds[t + 1], *args) for t in range(1, threads)]
    func(bounds[0], bounds[1], *args)
    for future in futures:
        future.result()


class Stepper:
    """``run_chunk(...)``: advance every live particle by ``n_steps`` (see the module docstring).

    Signature ``(states, alive, escape_step, step0, n_steps, h, thetas, forces, diffusion, rng,
    center, escape_r2, save_every, saved, save_index0, noise)``; ``thetas`` (n_steps, stages)
    holds the saddle angle at each step's stage times. Evaluates the parameters' part of the
    right-hand side once, its theta part once per step and stage (all particles share it), then
    the blocks of particles, on numba's number of threads (Python threads running the nogil
    compiled code; the numbers do not depend on the thread count).
    """

    def __init__(self, module, parameters: np.ndarray, n1: int, stages: int):
        self.module = module
        self.parameters = parameters
        self._hp = np.empty(module._N0)
        module.stage0(parameters, self._hp)
        self._n1 = n1
        self._stages = stages

    def __call__(self, states, alive, escape_step, step0, n_steps, h, thetas, forces, diffusion,
                 rng, center, escape_r2, save_every, saved, save_index0, noise):
        n_steps = int(n_steps)
        thetas = np.ascontiguousarray(np.asarray(thetas, dtype=float)[:n_steps])
        if thetas.shape != (n_steps, self._stages):
            raise ValueError(f"thetas: expected shape ({n_steps}, {self._stages}), got "
                             f"{thetas.shape}")
        n_particles = states.shape[0]
        threads = _threads() if n_steps * n_particles >= MIN_PARALLEL_WORK else 1
        ht = np.empty((n_steps, self._stages, self._n1))
        _run_split(self.module.stage1, n_steps, (thetas, self._hp, ht), threads)
        _run_split(self.module.blocks, n_particles,
                   (states, alive, escape_step, int(step0), n_steps, float(h), self._hp, ht,
                    forces, diffusion, rng, center, float(escape_r2), int(save_every), saved,
                    int(save_index0), noise), threads)


_MODULES: dict[str, tuple[object, int]] = {}


def stepper(plant: ca.Function, tableau: Tableau) -> Stepper:
    """Compiled stepper for a plant function (compiled module cached in-process and on disk).

    A :class:`~saddlectl.simulator.plant.PlantFunction` is compiled in its parametric form, so the
    compiled code (keyed by a hash of the generated text) is shared by every setup with the same
    plant kind, mode indices and scattering switch; its numbers are passed at run time.
    """
    _, parameters = _parametric(plant)
    text, _, n1 = stepper_source(plant, tableau)
    key = hashlib.sha256((STEPPER_VERSION + text).encode()).hexdigest()[:32]
    if key not in _MODULES:
        module = load_generated_module(f"_saddlectl_stepper_{key}", text, what="stepper")
        _MODULES[key] = (module, n1)
    module, n1 = _MODULES[key]
    return Stepper(module, parameters, n1, len(tableau.c0))


def seed_rng_states(seed_sequences: list[np.random.SeedSequence]) -> np.ndarray:
    """(n, 2) uint64 xoroshiro128++ states from one SeedSequence per particle (never all zero)."""
    states = np.array([s.generate_state(2, np.uint64) for s in seed_sequences], dtype=np.uint64)
    states[:, 0] |= np.uint64(1)
    return states
