"""Right-hand side of the surrogate plant as numba source, for the simulator's stepper.

The surrogate plant (:func:`~saddlectl.simulator.plant.parametric_surrogate_function`) is defined
as a CasADi SX expression like every plant. Translated instruction by instruction
(:mod:`saddlectl.symbolic.numba_codegen`) its ~5000 scalar operations and ~2500 parameters make a
straight-line kernel that numba needs minutes to compile. The same arithmetic written here
compiles in seconds: the time inputs' part as loops over coefficient arrays, the particle part
unrolled over the monomials only (about 700 lines for degree 8, 5 s to compile once per machine);
:mod:`saddlectl.simulator.kernels` uses this source for surrogate plants, and
``tests/simulator/test_force_surrogate.py`` checks it against the SX expression (to rounding).

What is evaluated, with ``p`` = (mass m, damping gamma, ellipticity e, centre c, 1 / a, C) as in
:meth:`~saddlectl.simulator.force_surrogate.ForceSurrogate.parameters`, the time inputs theta,
power scale P, offsets (dx, dy), s_x = sqrt((1 + e) / (1 - e)), s_y = 1 / s_x:

    xi_a = ((r_a - d_a) / s_a - c_a) / a_a,                   (d_z = 0, s_z = 1)
    F_a  = P / (s_x s_y s_a) sum_m [sum_q h_q(theta) C[q, a, m]] xi^e_m,
    dv_a/dt = F_a / m - gamma v_a + f_a / m.

Shared variant: ``stage1`` folds everything that depends on the time inputs into per-step numbers
(xi_a = r_a alpha_a + beta_a, and W[a, m] = P / (m s_x s_y s_a) sum_q h_q C[q, a, m]); the particle
part computes the monomials and sum_m W[a, m] xi^e_m per lane, in one loop over the lanes whose
body is unrolled over the monomials (monomials and sums stay in registers; LLVM vectorises the
lane loop). Per-particle variant: each lane combines its own harmonics, in loops over lanes
innermost. No fast-math.
"""

from __future__ import annotations

import numpy as np

from saddlectl.simulator.force_surrogate import monomial_exponents

#: Parameters before the surrogate's numbers: mass, damping rate, ellipticity (as in the plant).
N_SCALARS = 3

_COMMON = """
_M = {m}
_LOWER = np.array({lower}, dtype=np.int64)
_AXIS = np.array({axis}, dtype=np.int64)
_C0 = {c0}  # index of C[0, 0, 0] in the parameters


@_nb.njit(**_OPTS)
def _monomials(xi, phi):
    nl = xi.shape[1]
    for l in range(nl):
        phi[0, l] = 1.0
    for j in range(1, _M):
        lo = _LOWER[j]
        ax = _AXIS[j]
        for l in range(nl):
            phi[j, l] = phi[lo, l] * xi[ax, l]


@_nb.njit(**_OPTS)
def _scales(e):
    sx = math.sqrt((1.0 + e) / (1.0 - e))
    return sx, 1.0 / sx
"""

_SHARED = """

@_nb.njit(**_OPTS)
def stage1(n_lo, n_hi, drives, hp, ht):
    # per step and stage, for all particles: xi = r alpha + beta, and the weights W[a, m]
    mass = hp[0]
    sx, sy = _scales(hp[2])
    for n in range(n_lo, n_hi):
        for i in range(_S):
            h1 = ht[n, i]
            th = drives[n, i, 0]
            power = drives[n, i, 1]
            c2 = math.cos(2.0 * th)
            s2 = math.sin(2.0 * th)
            harm = (1.0, c2, s2, c2 * c2 - s2 * s2, 2.0 * s2 * c2)
            d = (drives[n, i, 2], drives[n, i, 3], 0.0)
            s = (sx, sy, 1.0)
            for a in range(3):
                h1[a] = hp[6 + a] / s[a]
                h1[3 + a] = -(d[a] / s[a] + hp[3 + a]) * hp[6 + a]
                gain = power / (sx * sy * s[a] * mass)
                c = _C0 + a * _M  # C[0, a, 0]; C[q, a, j] is hp[c + 3 q _M + j]
                for j in range(_M):  # contiguous in j (vectorised), each sum in q order
                    w = 0.0
                    w += harm[0] * hp[c + j]
                    w += harm[1] * hp[c + 3 * _M + j]
                    w += harm[2] * hp[c + 6 * _M + j]
                    w += harm[3] * hp[c + 9 * _M + j]
                    w += harm[4] * hp[c + 12 * _M + j]
                    h1[6 + a * _M + j] = gain * w


@_nb.njit(**_OPTS)
def _particle_part(st, f, hp, h1, k):
    # one pass over the lanes, the monomials and the three sums in registers (unrolled in the
    # monomials' order, each sum in j order): no per-monomial array traffic
    inv_mass = 1.0 / hp[0]
    gamma = hp[1]
{loads}
    for l in range(st.shape[1]):
        x0 = st[0, l] * h1[0] + h1[3]
        x1 = st[1, l] * h1[1] + h1[4]
        x2 = st[2, l] * h1[2] + h1[5]
        v0 = st[3, l]
        v1 = st[4, l]
        v2 = st[5, l]
        a0 = w0_0 - gamma * v0 + f[0, l] * inv_mass
        a1 = w1_0 - gamma * v1 + f[1, l] * inv_mass
        a2 = w2_0 - gamma * v2 + f[2, l] * inv_mass
{body}
        k[0, l] = v0
        k[1, l] = v1
        k[2, l] = v2
        k[3, l] = a0
        k[4, l] = a1
        k[5, l] = a2
"""

_PER_PARTICLE = """

@_nb.njit(**_OPTS)
def _particle_part(st, u, f, hp, k):
    nl = st.shape[1]
    xi = np.empty((3, nl))
    phi = np.empty((_M, nl))
    harm = np.empty((5, nl))
    gain = np.empty((3, nl))
    sx, sy = _scales(hp[2])
    s = (sx, sy, 1.0)
    inv_mass = 1.0 / hp[0]
    gamma = hp[1]
    for l in range(nl):
        c2 = math.cos(2.0 * u[0, l])
        s2 = math.sin(2.0 * u[0, l])
        harm[0, l] = 1.0
        harm[1, l] = c2
        harm[2, l] = s2
        harm[3, l] = c2 * c2 - s2 * s2
        harm[4, l] = 2.0 * s2 * c2
    for a in range(3):
        for l in range(nl):
            d = u[2 + a, l] if a < 2 else 0.0
            xi[a, l] = ((st[a, l] - d) / s[a] - hp[3 + a]) * hp[6 + a]
            gain[a, l] = u[1, l] / (sx * sy * s[a]) * inv_mass
    _monomials(xi, phi)
    for a in range(3):
        acc = np.zeros(nl)
        for q in range(5):
            base = _C0 + (q * 3 + a) * _M
            field = np.zeros(nl)
            for j in range(_M):
                c = hp[base + j]
                for l in range(nl):
                    field[l] += c * phi[j, l]
            for l in range(nl):
                acc[l] += harm[q, l] * field[l]
        for l in range(nl):
            k[a, l] = st[3 + a, l]
            k[3 + a, l] = gain[a, l] * acc[l] - gamma * st[3 + a, l] + f[a, l] * inv_mass
"""


def surrogate_parts(degree: int, *, per_particle: bool) -> tuple[str, str, int, int]:
    """(stage0 body, the variant's functions, hoisted lengths n0, n1) for a surrogate of ``degree``.

    The per-particle variant's functions leave out its (empty) ``stage1``, which the stepper
    template adds. ``stage0`` copies the parameters (n0 = their number); the shared variant's
    per-step numbers are alpha, beta (3 each) and W (3 M), n1 = 6 + 3 M.
    """
    exponents = monomial_exponents(degree)
    m = exponents.shape[0]
    lower, axis = [0], [0]
    index = {tuple(e): j for j, e in enumerate(exponents)}
    for e in exponents[1:]:
        ax = int(np.nonzero(e)[0][0])
        down = e.copy()
        down[ax] -= 1
        lower.append(index[tuple(down)])
        axis.append(ax)
    n0 = N_SCALARS + 6 + 15 * m
    common = _COMMON.format(m=m, lower=lower, axis=axis, c0=N_SCALARS + 6)
    body0 = "    for i in range(pp.shape[0]):\n        hp[i] = pp[i]"
    variant = common + (_PER_PARTICLE if per_particle else _shared_variant(lower, axis, m))
    return body0, variant, n0, (1 if per_particle else 6 + 3 * m)


def _shared_variant(lower: list[int], axis: list[int], m: int) -> str:
    """The shared variant's functions: the particle part unrolled over the ``m`` monomials.

    Monomial j is ``m{lower[j]} * x{axis[j]}`` (``x{axis[j]}`` itself on top of the constant one, as
    ``1.0 * x`` is), and is added to the three axes' sums as soon as it is made, in j order: the
    same operations in the same order as the loops over arrays they replace, with the monomials
    and sums in registers (1.5x faster at 1000 particles; the weights are loaded once per call).
    """
    loads = [f"    w{a}_{j} = h1[{6 + a * m + j}]" for j in range(m) for a in range(3)]
    body = []
    for j in range(1, m):
        body.append(f"        m{j} = m{lower[j]} * x{axis[j]}" if lower[j] else f"        m{j} = x{axis[j]}")
        body += [f"        a{a} += w{a}_{j} * m{j}" for a in range(3)]
    return _SHARED.format(loads="\n".join(loads), body="\n".join(body))
