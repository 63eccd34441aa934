"""Compiled ensemble steppers generated from a CasADi plant function.

The plant's right-hand side ``f(s, u, force) -> ds/dt`` (a CasADi SX Function; for the
simulator's plants its parametric form ``(s, u, force, p)`` with every number of the setup in
``p``, see :class:`~saddlectl.simulator.plant.PlantFunction`), ``u`` = (theta [rad], power scale
[1], beam offset dx, dy [m]) the time inputs, is translated to numba source by
:func:`saddlectl.symbolic.numba_codegen.staged_source`, split by what each instruction depends on.
This module appends a stochastic Runge–Kutta stepper for additive noise that advances the
particles as one block per thread in structure-of-arrays layout, so that LLVM vectorises the
right-hand side over particles, and caches the compiled module on disk, keyed by a hash of the
generated text. That text holds no number of the setup, so one compiled stepper serves every setup
with the same plant kind, mode indices and scattering switch. (A plant ``(s, theta, force)`` with
a scalar angle is accepted too; it sees ``u[0]``.)

Two variants, two generated modules (:func:`stepper`, ``per_particle``):

* **shared** (the default): the time inputs are the same for all particles, ``drives`` of shape
  (n_steps, stages, 4) holding ``u`` at each step's stage times. The right-hand side is split in
  three stages: the parameters (``stage0``, once per :class:`Stepper`), the time inputs and the
  parameters (``stage1``, once per step and stage, shared by all particles: the trigonometric
  functions of theta, the Jacobian of the linear plant...) and the particle's state
  (``_particle_part``).
* **per particle** (technical noise): ``u`` differs per particle. Besides ``drives``, an array
  ``technical_noise`` (n_steps, n_particles, 4), constant over each step, holds per particle the
  phase noise [rad], the relative intensity noise eps [1] and the pointing offsets dx, dy [m]; lane
  l of stage i of step n uses ``theta = drives[n, i, 0] + noise[n, p, 0]``, ``power =
  drives[n, i, 1] * (1 + noise[n, p, 1])``, ``dx = drives[n, i, 2] + noise[n, p, 2]``, ``dy =
  drives[n, i, 3] + noise[n, p, 3]``. Only the parameters' part is hoisted (``stage0``);
  everything else, the trigonometric functions of theta included, is evaluated per lane.

Layout and speed (see ``benchmarks/bench_simulator.py``): the right-hand side loops over the
particles of a block; each thread (one compiled call, ``advance``, per thread and call) advances
its share of the particles in blocks of at most :data:`BLOCK_LANES` lanes, one after the other,
so that a block's arrays stay in the core's cache, and in time tiles of :func:`tile_steps` steps:
it computes the shared variant's ``stage1`` numbers of a tile into a buffer of at most
:data:`TILE_BYTES` and advances every block through that tile before the next (the vectorial
surrogate's 1.5k numbers per stage would otherwise stream through memory: 49 MB per call of
4096 steps, read once per block). The tiles and blocks cut the run as chunking does: the numbers
do not depend on them.
In the shared variant exp is the only transcendental function left per particle (the field is
factored so that trigonometric functions depend on theta alone), and it is not vectorised (no
SVML), so LLVM calls it per lane; divisions by hoisted values are multiplications by their hoisted
reciprocals. Where the time goes (full paraxial plant, 256 particles, one thread, SRA3: 41 ns of
CPU per particle-step on this project's 2-core test machine): the three right-hand sides 57 % (a
third of it the three exp calls, 2.9 ns each), the six normals 20 %, the stage sums, the update
and the escape test the rest. Fast-math stays off: results are IEEE operations in
a fixed order, the same for any thread count, block split or vector width. (The two variants stage
the divisions differently, so with zero technical noise they agree to rounding, not bit for bit.)

Integrator: Rößler's SRA schemes for additive noise (A. Rößler, SIAM J. Numer. Anal. 48, 922
(2010)), here for dv = a(t, r, v) dt + b dW with a constant diffusion b per axis:

    H_i = X_n + h sum_j A0_ij a(t_n + c0_j h, H_j) + B0_i b chi,   chi = (dW + dZ / sqrt 3) / 2
    X_{n+1} = X_n + h sum_i alpha_i a(t_n + c0_i h, H_i) + b dW

with dW, dZ independent N(0, h) (chi = I_(1,0) / h). SRA1 (2 stages) has strong order 1.5 and weak
order 2; SRA3 (3 stages, deterministic part Kutta's third-order method) strong order 1.5; its
weak order for additive noise is 3 in Rößler's analysis, but on the linear test problem of
``tests/test_simulate_integrator.py`` the second moments converge at order 2 (with a ten times
smaller constant than SRA1), which is what :attr:`Tableau.weak_order` records.

``run_chunk(..., brownian=normals)`` replays given standard normals instead of the internal
generator, shape (n_steps, particles, 2, 3) holding (dW / sqrt h, sqrt 3 (2 chi / sqrt h - dW /
sqrt h)) per axis, so that one Brownian path can be integrated at several step sizes (convergence
tests, noise-free runs with zeros).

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

from saddlectl.simulator.rng import POOL_SIZE, spawned_states, uint32_words
from saddlectl.simulator.surrogate_kernels import surrogate_parts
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

STEPPER_VERSION = "saddlectl-sra-stepper-8"
#: ``brownian`` of :meth:`Stepper.__call__` / ``blocks`` meaning "use the internal generator".
NO_REPLAY = np.empty((0, 0, 2, 3))
#: ``technical_noise`` of ``blocks`` in the shared variant (unused there).
NO_TECHNICAL_NOISE = np.empty((0, 0, 4))
#: Number of time inputs u of a plant (theta, power scale, dx, dy).
N_INPUTS = 4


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
PER_PARTICLE = {per_particle}


@_nb.njit(**_OPTS)
def stage0(pp, hp):
    # the parameters' part of the right-hand side, once per Stepper
{body0}
{variant}

@_nb.njit(**_OPTS)
def blocks(lo, hi, states, alive, escape_step, step0, n_steps, h, hp, ht, drives, technical,
           forces, diffusion, rng, center, escape_scale, escape_r2, save_every, saved, save_index0,
           brownian):
    # Particles lo..hi-1 as one block in structure-of-arrays layout (lane l = particle lo + l),
    # so that LLVM vectorises the loops over lanes; lanes are independent and every operation is
    # IEEE (no fast-math), so each particle's numbers do not depend on the block bounds or on
    # which thread runs it. Unused and escaped lanes sit at `center` and are not stored.
    nl = hi - lo
    external = brownian.shape[0] > 0
    sqrt_h = math.sqrt(h)
    x = np.empty((6, nl))
    st = np.empty((6, nl))
    k = np.empty((_S, 6, nl))
    f = np.empty((3, nl))
    u = np.zeros((4, nl))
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
                        g[2 * a, l] = brownian[n, lo + l, 0, a]
                        g[2 * a + 1, l] = brownian[n, lo + l, 1, a]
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
                    d = (x[a, l] - center[a]) * escape_scale[a]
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


@_nb.njit(**_OPTS)
def advance(lo, hi, lanes, tile, states, alive, escape_step, step0, n_steps, h, hp, drives,
            technical, forces, diffusion, rng, center, escape_scale, escape_r2, save_every, saved,
            save_index0, brownian):
    # One thread's particles lo..hi-1 over n_steps, in time tiles of at most `tile` steps: the
    # time inputs' part of a tile (stage1) is computed here into a buffer that stays in the
    # core's cache, then every block of at most `lanes` lanes advances through the tile (the
    # blocks as if the run were chunked at the tiles' edges: the same numbers).
    ht = np.empty((0 if PER_PARTICLE else min(tile, n_steps), _S, _N1))
    for t0 in range(0, n_steps, tile):
        m = min(tile, n_steps - t0)
        sub = drives[t0:t0 + m]
        stage1(0, m, sub, hp, ht)
        for b in range(lo, hi, lanes):
            blocks(b, min(hi, b + lanes), states, alive, escape_step, step0 + t0, m, h, hp, ht,
                   sub, technical[t0:t0 + m], forces, diffusion, rng, center, escape_scale,
                   escape_r2, save_every, saved, save_index0, brownian[t0:t0 + m])
"""

_SHARED = """

@_nb.njit(**_OPTS)
def stage1(n_lo, n_hi, drives, hp, ht):
    # the time inputs' part of the right-hand side, per step and stage (all particles share it)
{loads1}
    for n in range(n_lo, n_hi):
        for i in range(_S):
            h1 = ht[n, i]
{body1}


@_nb.njit(**_OPTS)
def _particle_part(st, f, hp, h1, k):
    # the rest of the right-hand side for every lane of a block: a loop that LLVM vectorises
{loads2}
    for l in range(st.shape[1]):
{body2}
"""

#: ``stage1`` of the per-particle variant (also of the surrogate's loop kernels)
_NO_SHARED_STAGE = """

@_nb.njit(**_OPTS)
def stage1(n_lo, n_hi, drives, hp, ht):
    # nothing is shared by the particles: their time inputs differ
    pass
"""

_PER_PARTICLE = _NO_SHARED_STAGE + """

@_nb.njit(**_OPTS)
def _particle_part(st, u, f, hp, k):
    # the right-hand side but its parameters' part, for every lane of a block (lane l's time
    # inputs in u[:, l])
{loads1}
    for l in range(st.shape[1]):
{body1}
"""


def _indent(lines, depth: int) -> str:
    return "\n".join(" " * (4 * depth) + line for line in lines)


def _step_code(tableau: Tableau, per_particle: bool) -> tuple[list[str], list[str]]:
    """Per-call coefficient lines and the unrolled stages and update of one SRA step.

    The same operations, in the same order, as ``H_i = X + sum_j (h A0_ij) k_j + (B0_i b) chi``
    and ``X += h sum_i alpha_i k_i; V += b dW``, with the vanishing terms left out. In the
    per-particle variant each stage first combines each lane's time inputs ``u`` (see the module
    docstring).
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
        if per_particle:
            lines += [f"    u[0, l] = drives[n, {i}, 0] + technical[n, lo + l, 0]",
                      f"    u[1, l] = drives[n, {i}, 1] * (1.0 + technical[n, lo + l, 1])",
                      f"    u[2, l] = drives[n, {i}, 2] + technical[n, lo + l, 2]",
                      f"    u[3, l] = drives[n, {i}, 3] + technical[n, lo + l, 3]",
                      f"_particle_part(st, u, f, hp, k[{i}])"]
        else:
            lines.append(f"_particle_part(st, f, hp, ht[n, {i}], k[{i}])")
    weights = [(i, a) for i, a in enumerate(tableau.alpha) if a != 0.0]
    lines.append("for l in range(nl):")
    for q in range(6):
        acc = " + ".join(f"{a!r} * k[{i}, {q}, l]" for i, a in weights)
        noise = f" + diffusion[{q - 3}] * dw[{q - 3}, l]" if q >= 3 else ""
        lines.append(f"    x[{q}, l] = (x[{q}, l] + h * ({acc})){noise}")
    return coefficients, lines


def _parametric(plant: ca.Function) -> tuple[ca.Function, np.ndarray]:
    """(s, u, f, p) -> ds/dt and p: the plant's parametric form, or the plant with no p.

    A plant whose second input is a scalar angle (``(s, theta, f)``) is wrapped to take ``u``
    and use ``u[0]``.
    """
    parametric = getattr(plant, "parametric", None)
    func, values = ((parametric, np.asarray(plant.parameters, dtype=float))
                    if parametric is not None else (plant, np.zeros(0)))
    n_u = func.numel_in(1)
    if n_u == N_INPUTS:
        return func, values
    if n_u != 1:
        raise ValueError(f"plant {func.name()!r}: input 1 has {n_u} entries, expected the angle "
                         f"theta (1) or the time inputs u ({N_INPUTS})")
    args = [ca.SX.sym(func.name_in(i), func.sparsity_in(i)) for i in range(func.n_in())]
    u = ca.SX.sym("u", N_INPUTS)
    out = func.call([args[0], u[0], *args[2:]])
    return ca.Function(func.name(), [args[0], u, *args[2:]], out,
                       [func.name_in(0), "u", *(func.name_in(i) for i in range(2, func.n_in()))],
                       [func.name_out(j) for j in range(func.n_out())]), values


def stepper_source(plant: ca.Function, tableau: Tableau, *,
                   per_particle: bool = False) -> tuple[str, int, int]:
    """Source of the stepper module for ``plant``, and its hoisted-array lengths (stages 0, 1).

    ``plant`` is ``(s, u, f) -> ds/dt``, or ``(s, u, f, p) -> ds/dt`` with numbers ``p`` (the
    ``parametric`` form of a :class:`~saddlectl.simulator.plant.PlantFunction`). Its instructions
    are split by :func:`~saddlectl.symbolic.numba_codegen.staged_source` into those of the
    parameters alone (``stage0``, once per :class:`Stepper`) and, in the shared variant, of the
    time inputs ``u`` and the parameters (``stage1``, once per step and stage for all particles)
    and the rest (``_particle_part``, called by ``blocks``, the SRA steps of a block of particles);
    with ``per_particle`` (see the module docstring) ``_particle_part`` does all but ``stage0``.
    A plant of the vectorial field's force surrogate (its :attr:`surrogate` set) gets the same
    arithmetic as numba source of its own instead (:mod:`saddlectl.simulator.surrogate_kernels`).
    """
    func, _ = _parametric(plant)
    has_p = func.n_in() == 4
    params = [["pp[{}]"] if has_p else []]
    surrogate = getattr(plant, "surrogate", None)
    if surrogate is not None:
        body0, variant, n0, n1 = surrogate_parts(surrogate.degree, per_particle=per_particle)
        if per_particle:
            variant = _NO_SHARED_STAGE + variant
        head = (f"# Stepper of {func.name()!r} (loops of saddlectl.simulator.surrogate_kernels).\n"
                "import math\n\nimport numpy as np\n\n")
        return _module_text(head, tableau, per_particle, body0, variant, n0, n1), n0, n1
    if per_particle:
        staged = numba_codegen.staged_source(
            func, [[3] if has_p else [], [0, 1, 2]], ["st[{}, l]", "u[{}, l]", "f[{}, l]"] + params[0],
            ["hp[{}]"], ["k[{}, l]"], reciprocals=RECIPROCALS)
        n0, n1 = max(1, staged.n_hoisted[0]), 1
        variant = _PER_PARTICLE.format(loads1=_indent(staged.loads[1], 1),
                                       body1=_indent(staged.bodies[1], 2))
        kinds = "parameters, particle"
    else:
        staged = numba_codegen.staged_source(
            func, [[3] if has_p else [], [1], [0, 2]],
            ["st[{}, l]", "drives[n, i, {}]", "f[{}, l]"] + params[0],
            ["hp[{}]", "h1[{}]"], ["k[{}, l]"], reciprocals=RECIPROCALS)
        n0, n1 = (max(1, n) for n in staged.n_hoisted)
        variant = _SHARED.format(loads1=_indent(staged.loads[1], 1),
                                 body1=_indent(staged.bodies[1], 3),
                                 loads2=_indent(staged.loads[2], 1),
                                 body2=_indent(staged.bodies[2], 2))
        kinds = "parameters, time inputs, particle"
    head = (f"# Generated by saddlectl.simulator.kernels ({numba_codegen.CODEGEN_VERSION}; helpers "
            f"{numba_codegen.HELPERS_FINGERPRINT}).\nimport math\n\nimport numpy as np\n\n")
    if staged.helpers:
        head += "from saddlectl.symbolic.sx_helpers import jit_helper\n"
        head += "".join(f"{h} = jit_helper({h!r})\n" for h in staged.helpers)
    counts = ", ".join(str(c) for c in staged.n_instructions)
    head = (f"# Stepper of {func.name()!r}: {func.n_instructions()} instructions; per stage "
            f"({kinds}): {counts}; hoisted {staged.n_hoisted}.\n" + head)
    text = _module_text(head, tableau, per_particle, _indent(staged.bodies[0], 1), variant, n0, n1)
    return text, n0, n1


def _module_text(head: str, tableau: Tableau, per_particle: bool, body0: str, variant: str,
                 n0: int, n1: int) -> str:
    """The stepper module: ``head``, the template with ``stage0``'s body and the variant's functions."""
    coefficients, step_lines = _step_code(tableau, per_particle)
    name = "per-particle inputs" if per_particle else "shared inputs"
    return head + _TEMPLATE.format(
        coefficients=_indent(coefficients, 1), stages_code=_indent(step_lines, 2),
        version=f"{STEPPER_VERSION}, {tableau.name}, {name}", stages=len(tableau.c0), n0=n0,
        n1=n1, per_particle=bool(per_particle), rng=RNG_FINGERPRINT, body0=body0, variant=variant)


def drive_inputs(theta_rad, power_scale=1.0) -> np.ndarray:
    """``drives`` of :meth:`Stepper.__call__`: (n_steps, stages, 4) time inputs shared by all particles.

    Parameters
    ----------
    theta_rad : array (n_steps, stages)
        Saddle angle [rad] at each step's stage times.
    power_scale : float or array (n_steps, stages)
        Power factor P(t) / P [1] at the same times.

    Returns
    -------
    ndarray (n_steps, stages, 4)
        Columns theta [rad], power scale [1], beam offsets dx, dy [m] (zero).
    """
    theta_rad = np.asarray(theta_rad, dtype=float)
    drives = np.zeros((*theta_rad.shape, N_INPUTS))
    drives[..., 0] = theta_rad
    drives[..., 1] = power_scale
    return drives


def _threads() -> int:
    """Worker threads: numba's setting (``numba.set_num_threads``, ``NUMBA_NUM_THREADS``)."""
    import numba

    return int(numba.get_num_threads())


_POOL: concurrent.futures.ThreadPoolExecutor | None = None
_POOL_SIZE = 0
_POOL_LOCK = threading.Lock()

#: Below this many particle-steps per call (about 0.2 ms of work) the stepper runs on one thread.
MIN_PARALLEL_WORK = 2000


#: A thread advances its particles in blocks of at most this many lanes, one after the other,
#: so that a block's working set stays in the core's L2 cache (with the time tiles, 1000
#: particles on one thread, CPU time: the vectorial surrogate 85, 77 and 75 ns per particle-step
#: in blocks of 128, 256 and 512 lanes, the full paraxial plant 43-45 ns for 128 to 1000; 64
#: lanes are too few to amortise the surrogate's loops). The numbers do not depend on it.
BLOCK_LANES = 256

#: A thread computes the shared time inputs' part (``stage1``) for tiles of steps whose numbers
#: take at most this many bytes, and advances its blocks through one tile before the next, so
#: that they read them from the core's cache (the vectorial surrogate: 12 kB per step, 21 steps a
#: tile; the full paraxial plant 0.2 kB, :data:`MAX_TILE_STEPS`). The numbers do not depend on it.
TILE_BYTES = 2**18
#: The most steps of a tile.
MAX_TILE_STEPS = 1024


def tile_steps(n1: int, stages: int) -> int:
    """Steps per tile of a stepper with ``n1`` hoisted numbers per stage (:data:`TILE_BYTES`)."""
    return max(1, min(MAX_TILE_STEPS, TILE_BYTES // (8 * stages * max(1, n1))))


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

    Signature ``(states, alive, escape_step, step0, n_steps, h, drives, forces, diffusion, rng,
    center, escape_r2, save_every, saved, save_index0, *, brownian=None, technical_noise=None,
    escape_scale=None)``;
    ``drives`` (n_steps, stages, 4) holds the time inputs u (theta [rad], power scale [1], dx, dy
    [m]) at each step's stage times (:func:`drive_inputs`); ``brownian`` replays standard normals
    (``None``: the particles' own generators); ``technical_noise`` (n_steps, n_particles, 4) is
    required by a per-particle stepper and refused by a shared one (:attr:`per_particle`); a
    particle escapes when sum_a ((x_a - center_a) escape_scale_a)^2 > escape_r2 (``escape_scale``
    (3,), default ones: a sphere of radius sqrt(escape_r2); 1 / semi-axes with escape_r2 = 1: an
    ellipsoid). Evaluates
    the parameters' part of the right-hand side once, in the shared variant its time-input part
    once per step and stage (all particles share it), then the blocks of particles, on numba's
    number of threads (Python threads running the nogil compiled code; the numbers do not depend
    on the thread count).
    """

    def __init__(self, module, parameters: np.ndarray, n1: int, stages: int):
        self.module = module
        self.parameters = parameters
        self.per_particle = bool(module.PER_PARTICLE)
        self._hp = np.empty(module._N0)
        module.stage0(parameters, self._hp)
        self._n1 = n1
        self._stages = stages

    def __call__(self, states, alive, escape_step, step0, n_steps, h, drives, forces, diffusion,
                 rng, center, escape_r2, save_every, saved, save_index0, *, brownian=None,
                 technical_noise=None, escape_scale=None):
        n_steps = int(n_steps)
        n_particles = states.shape[0]
        drives = np.ascontiguousarray(np.asarray(drives, dtype=float)[:n_steps])
        if drives.shape != (n_steps, self._stages, N_INPUTS):
            raise ValueError(f"drives: expected shape ({n_steps}, {self._stages}, {N_INPUTS}), "
                             f"got {drives.shape}")
        brownian = NO_REPLAY if brownian is None else brownian
        if self.per_particle:
            if technical_noise is None:
                raise ValueError("technical_noise: a per-particle stepper needs an array "
                                 f"({n_steps}, {n_particles}, {N_INPUTS})")
            technical = np.ascontiguousarray(np.asarray(technical_noise, dtype=float)[:n_steps])
            if technical.shape != (n_steps, n_particles, N_INPUTS):
                raise ValueError(f"technical_noise: expected shape ({n_steps}, {n_particles}, "
                                 f"{N_INPUTS}), got {technical.shape}")
        elif technical_noise is not None:
            raise ValueError("technical_noise: this stepper shares its time inputs between the "
                             "particles; build it with stepper(..., per_particle=True)")
        else:
            technical = NO_TECHNICAL_NOISE
        scale = np.ones(3) if escape_scale is None else np.asarray(escape_scale, dtype=float)
        threads = _threads() if n_steps * n_particles >= MIN_PARALLEL_WORK else 1
        _run_split(self.module.advance, n_particles,
                   (BLOCK_LANES, tile_steps(self._n1, self._stages), states, alive, escape_step,
                    int(step0), n_steps, float(h), self._hp, drives, technical, forces, diffusion,
                    rng, center, scale, float(escape_r2), int(save_every), saved,
                    int(save_index0), brownian), threads)


_MODULES: dict[str, tuple[object, int]] = {}
#: (id of a cached parametric plant function, tableau, variant) -> (that function, module key, n1):
#: the generated text of a plant structure is made once per process (15-35 ms per call otherwise,
#: serial work in every simulate call).
_SOURCES: dict[tuple[int, str, bool], tuple[ca.Function, str, int]] = {}


def stepper(plant: ca.Function, tableau: Tableau, *, per_particle: bool = False) -> Stepper:
    """Compiled stepper for a plant function (compiled module cached in-process and on disk).

    A :class:`~saddlectl.simulator.plant.PlantFunction` is compiled in its parametric form, so the
    compiled code (keyed by a hash of the generated text) is shared by every setup with the same
    plant kind, mode indices and scattering switch; its numbers are passed at run time.
    ``per_particle`` selects the variant whose time inputs differ per particle (technical noise;
    a separate module, see the module docstring). The text of a plant structure is generated once
    per process (keyed by its cached parametric function); a plain CasADi plant every time.
    """
    func, parameters = _parametric(plant)
    # a plant's parametric form is cached (one object per structure), so its id names its text
    shared = getattr(plant, "parametric", None) is func
    source_key = (id(func), tableau.name, bool(per_particle))
    if shared and source_key in _SOURCES:
        _, key, n1 = _SOURCES[source_key]  # (the entry keeps func alive: its id is not reused)
        return Stepper(_MODULES[key][0], parameters, n1, len(tableau.c0))
    text, _, n1 = stepper_source(plant, tableau, per_particle=per_particle)
    key = hashlib.sha256((STEPPER_VERSION + text).encode()).hexdigest()[:32]
    if key not in _MODULES:
        module = load_generated_module(f"_saddlectl_stepper_{key}", text, what="stepper")
        _MODULES[key] = (module, n1)
    module, n1 = _MODULES[key]
    if shared:
        _SOURCES[source_key] = (func, key, n1)
    return Stepper(module, parameters, n1, len(tableau.c0))


def seed_rng_states(seed_sequences: list[np.random.SeedSequence]) -> np.ndarray:
    """(n, 2) uint64 xoroshiro128++ states from one SeedSequence per particle (never all zero)."""
    states = np.array([s.generate_state(2, np.uint64) for s in seed_sequences], dtype=np.uint64)
    states[:, 0] |= np.uint64(1)
    return states


def spawned_rng_states(seed: int, n: int) -> np.ndarray:
    """``seed_rng_states(np.random.SeedSequence(seed).spawn(n))``, computed in compiled code.

    The same words (numpy's SeedSequence hash, :func:`saddlectl.simulator.rng.spawned_states`)
    in about 0.1 us per particle instead of 8 us (8 ms of serial work per simulate call of 1000
    particles).
    """
    if not 0 <= n < 2**32:
        raise ValueError(f"n: got {n}, expected 0 <= n < 2**32 (one 32-bit spawn key word)")
    run = uint32_words(int(seed))
    padded = np.zeros(max(run.size, POOL_SIZE), dtype=np.uint64)
    padded[:run.size] = run
    states = np.empty((n, 2), dtype=np.uint64)
    spawned_states(padded, 0, n, states)
    states[:, 0] |= np.uint64(1)
    return states
