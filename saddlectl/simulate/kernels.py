"""Compiled ensemble steppers generated from a CasADi plant function.

The plant's right-hand side ``f(s, theta, force) -> ds/dt`` (a CasADi SX Function) is translated to
numba source by :mod:`saddlectl.symbolic.numba_codegen`; this module appends a stochastic
Runge–Kutta stepper for additive noise, vectorised over particles with ``numba.prange`` (both
cores), and caches the compiled module on disk, keyed by a hash of the generated text (and so of
the model).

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

Random numbers: a xoroshiro128+ generator per particle (state seeded from a spawned
:class:`numpy.random.SeedSequence`), Box–Muller normals; the streams do not depend on the thread
count, so a seed gives the same trajectories on any machine.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import casadi as ca
import numpy as np

from saddlectl.symbolic import numba_codegen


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

STEPPER_VERSION = "saddlectl-sra-stepper-2"
NO_NOISE = np.empty((0, 0, 2, 3))

_TEMPLATE = '''

# --- ensemble stepper (appended by saddlectl.simulate.kernels) ---
import numba as _nb

_OPTS = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)
rhs = _nb.njit(**_OPTS)(rhs)

_C0 = np.array({c0!r})
_A0 = np.array({a0!r})
_B0 = np.array({b0!r})
_ALPHA = np.array({alpha!r})
_S = {stages}
_U24 = np.uint64(24)
_U40 = np.uint64(40)
_U16 = np.uint64(16)
_U37 = np.uint64(37)
_U27 = np.uint64(27)
_U11 = np.uint64(11)


@_nb.njit(inline="always", **_OPTS)
def _uniform(state, p):
    s0 = state[p, 0]
    s1 = state[p, 1]
    result = s0 + s1
    s1 = s1 ^ s0
    state[p, 0] = ((s0 << _U24) | (s0 >> _U40)) ^ s1 ^ (s1 << _U16)
    state[p, 1] = (s1 << _U37) | (s1 >> _U27)
    return (result >> _U11) * (1.0 / 9007199254740992.0)


@_nb.njit(inline="always", **_OPTS)
def _normal_pair(state, p):
    u1 = 1.0 - _uniform(state, p)
    u2 = _uniform(state, p)
    rad = math.sqrt(-2.0 * math.log(u1))
    return rad * math.cos(2.0 * math.pi * u2), rad * math.sin(2.0 * math.pi * u2)


@_nb.njit(parallel=True, **_OPTS)
def run_chunk(states, alive, escape_step, step0, n_steps, h, thetas, forces, diffusion, rng,
              center, escape_r2, save_every, saved, save_index0, noise):
    """Advance every live particle by n_steps; see saddlectl.simulate.kernels."""
    n_particles = states.shape[0]
    external = noise.shape[0] > 0
    sqrt_h = math.sqrt(h)
    for p in _nb.prange(n_particles):
        if not alive[p]:
            continue
        x = states[p].copy()
        stage = np.empty(6)
        k = np.empty((_S, 6))
        th = np.empty(1)
        f = forces[p].copy()
        dw = np.empty(3)
        chi = np.empty(3)
        for n in range(n_steps):
            for a in range(3):
                if external:
                    g1 = noise[n, p, 0, a]
                    g2 = noise[n, p, 1, a]
                else:
                    g1, g2 = _normal_pair(rng, p)
                dw[a] = g1 * sqrt_h
                chi[a] = 0.5 * (g1 + g2 / math.sqrt(3.0)) * sqrt_h
            for i in range(_S):
                for q in range(6):
                    acc = x[q]
                    for j in range(i):
                        acc += h * _A0[i, j] * k[j, q]
                    stage[q] = acc
                if _B0[i] != 0.0:
                    for a in range(3):
                        stage[3 + a] += _B0[i] * diffusion[a] * chi[a]
                th[0] = thetas[n, i]
                rhs(stage, th, f, k[i])
            for q in range(6):
                acc = 0.0
                for i in range(_S):
                    acc += _ALPHA[i] * k[i, q]
                x[q] += h * acc
            for a in range(3):
                x[3 + a] += diffusion[a] * dw[a]
            r2 = 0.0
            for a in range(3):
                r2 += (x[a] - center[a]) ** 2
            step = step0 + n + 1
            if not (r2 <= escape_r2):
                alive[p] = False
                escape_step[p] = step
                break
            if step % save_every == 0:
                idx = step // save_every - save_index0
                if 0 <= idx < saved.shape[0]:
                    for q in range(6):
                        saved[idx, p, q] = x[q]
        states[p] = x
'''


def stepper_source(plant: ca.Function, tableau: Tableau) -> str:
    """Python source of the ensemble stepper module for ``plant`` (s, theta, force) -> ds/dt."""
    text = numba_codegen.numba_source(plant, "rhs")
    return text + _TEMPLATE.format(c0=tableau.c0, a0=tableau.a0, b0=tableau.b0,
                                   alpha=tableau.alpha, stages=len(tableau.c0))


_STEPPERS: dict[str, object] = {}


def stepper(plant: ca.Function, tableau: Tableau):
    """Compiled ``run_chunk`` for a plant function (cached in-process and on disk)."""
    text = stepper_source(plant, tableau)
    key = hashlib.sha256((STEPPER_VERSION + text).encode()).hexdigest()[:32]
    if key not in _STEPPERS:
        name = f"_saddlectl_stepper_{key}"
        path = numba_codegen.kernel_cache_dir() / f"{name}.py"
        numba_codegen._write_atomic(path, text)
        _STEPPERS[key] = numba_codegen._exec_module(name, path).run_chunk
    return _STEPPERS[key]


def seed_rng_states(seed_sequences: list[np.random.SeedSequence]) -> np.ndarray:
    """(n, 2) uint64 xoroshiro128+ states from one SeedSequence per particle (never all zero)."""
    states = np.array([s.generate_state(2, np.uint64) for s in seed_sequences], dtype=np.uint64)
    states[:, 0] |= np.uint64(1)
    return states
