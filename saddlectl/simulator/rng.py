"""Random numbers of the simulator's steppers: xoroshiro128++ streams and ziggurat normals.

Compiled once per machine (numba's on-disk cache) and imported by every generated stepper module
(:mod:`saddlectl.simulator.kernels`), which records a fingerprint of this file's text.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_OPTS = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)


def _ziggurat_tables(layers: int = 256):
    """Marsaglia & Tsang's ziggurat for the standard normal, in numpy's 52-bit layout.

    ``r`` is the base strip's edge for 256 equal-area layers and ``v`` their area
    (``r f(r) + sqrt(pi/2) erfc(r/sqrt2)``, both from a 40-digit solve that closes the top
    layer). Returns (ki, wi, fi): acceptance thresholds [uint64], layer widths / 2^52 and
    f(x_i) = exp(-x_i^2/2).
    """
    r, v = 3.6541528853610088, 0.0049286732339746553
    scale = 2.0**52
    ki = [0] * layers
    wi = [0.0] * layers
    fi = [0.0] * layers
    dn = tn = r
    q = v / math.exp(-0.5 * dn * dn)
    ki[0] = int(dn / q * scale)
    wi[0], wi[-1] = q / scale, dn / scale
    fi[0], fi[-1] = 1.0, math.exp(-0.5 * dn * dn)
    for i in range(layers - 2, 0, -1):
        dn = math.sqrt(-2.0 * math.log(v / dn + math.exp(-0.5 * dn * dn)))
        ki[i + 1] = int(dn / tn * scale)
        tn = dn
        fi[i] = math.exp(-0.5 * dn * dn)
        wi[i] = dn / scale
    return ki, wi, fi, r


_KI, _WI, _FI, _ZIG_R = _ziggurat_tables()
_ZIG_KI = np.array(_KI, dtype=np.uint64)
_ZIG_WI = np.array(_WI)
_ZIG_FI = np.array(_FI)
_ZIG_INV_R = 1.0 / _ZIG_R
_U8 = np.uint64(8)
_U9 = np.uint64(9)
_U11 = np.uint64(11)
_U17 = np.uint64(17)
_U47 = np.uint64(47)
_U49 = np.uint64(49)
_U15 = np.uint64(15)
_U21 = np.uint64(21)
_U28 = np.uint64(28)
_U36 = np.uint64(36)
_U1 = np.uint64(1)
_U255 = np.uint64(255)
_MANTISSA = np.uint64(0x000FFFFFFFFFFFFF)


@numba.njit(**_OPTS)
def _next(s0, s1):
    # xoroshiro128++ (Blackman & Vigna): every output bit is usable
    t = s0 + s1
    result = ((t << _U17) | (t >> _U47)) + s0
    s1 = s1 ^ s0
    s0 = ((s0 << _U49) | (s0 >> _U15)) ^ s1 ^ (s1 << _U21)
    s1 = (s1 << _U28) | (s1 >> _U36)
    return result, s0, s1


@numba.njit(**_OPTS)
def _uniform(s0, s1):
    # in [0, 1), 53 random bits
    r, s0, s1 = _next(s0, s1)
    return (r >> _U11) * (1.0 / 9007199254740992.0), s0, s1


@numba.njit(**_OPTS)
def _normal_slow(idx, x, s0, s1):
    # the 0.7 % of draws outside the layers' rectangles: base strip tail or a wedge (idx: int64)
    if idx == 0:
        while True:
            u1, s0, s1 = _uniform(s0, s1)
            u2, s0, s1 = _uniform(s0, s1)
            xx = -_ZIG_INV_R * math.log1p(-u1)
            yy = -math.log1p(-u2)
            if yy + yy > xx * xx:
                return (-(_ZIG_R + xx) if x < 0.0 else _ZIG_R + xx), True, s0, s1
    u, s0, s1 = _uniform(s0, s1)
    if (_ZIG_FI[idx - 1] - _ZIG_FI[idx]) * u + _ZIG_FI[idx] < math.exp(-0.5 * x * x):
        return x, True, s0, s1
    return x, False, s0, s1


@numba.njit(**_OPTS)
def _normal(s0, s1):
    # standard normal by the ziggurat method (one 64-bit draw 99.3 % of the time)
    while True:
        r, s0, s1 = _next(s0, s1)
        idx = np.int64(r & _U255)
        rabs = (r >> _U9) & _MANTISSA
        x = rabs * _ZIG_WI[idx]
        if (r >> _U8) & _U1:
            x = -x
        if rabs < _ZIG_KI[idx]:
            return x, s0, s1
        x, ok, s0, s1 = _normal_slow(idx, x, s0, s1)
        if ok:
            return x, s0, s1


@numba.njit(**_OPTS)
def normals(r0, r1, g, raw, bad):
    """Six standard normals per lane, g[d, l], from lane l's xoroshiro128++ stream.

    The ziggurat's fast path for all lanes and draws at once (a loop LLVM vectorises), then the
    rare rejected draws (0.7 % each) finished one by one from the same lane's stream.
    """
    nl = r0.shape[0]
    for l in range(nl):
        bad[l] = 0
    for d in range(6):
        for l in range(nl):
            s0 = r0[l]
            s1 = r1[l]
            t = s0 + s1
            r = ((t << _U17) | (t >> _U47)) + s0
            s1 = s1 ^ s0
            r0[l] = ((s0 << _U49) | (s0 >> _U15)) ^ s1 ^ (s1 << _U21)
            r1[l] = (s1 << _U28) | (s1 >> _U36)
            idx = r & _U255
            rabs = (r >> _U9) & _MANTISSA
            sign = 1.0 - 2.0 * np.float64((r >> _U8) & _U1)
            g[d, l] = sign * (rabs * _ZIG_WI[idx])
            raw[d, l] = r
            bad[l] |= np.uint64(rabs >= _ZIG_KI[idx]) << np.uint64(d)
    for l in range(nl):
        if bad[l]:
            s0 = r0[l]
            s1 = r1[l]
            for d in range(6):
                if (bad[l] >> np.uint64(d)) & _U1:
                    idx = np.int64(raw[d, l] & _U255)
                    x, ok, s0, s1 = _normal_slow(idx, g[d, l], s0, s1)
                    if not ok:
                        x, s0, s1 = _normal(s0, s1)
                    g[d, l] = x
            r0[l] = s0
            r1[l] = s1


# numpy's SeedSequence (numpy/random/bit_generator.pyx): its hash constants and pool size
_INIT_A = np.uint64(0x43B0D7E5)
_MULT_A = np.uint64(0x931E8875)
_INIT_B = np.uint64(0x8B51F9DD)
_MULT_B = np.uint64(0x58F38DED)
_MIX_MULT_L = np.uint64(0xCA01F9DD)
_MIX_MULT_R = np.uint64(0x4973F715)
_MASK32 = np.uint64(0xFFFFFFFF)
_U16 = np.uint64(16)
_U32 = np.uint64(32)
POOL_SIZE = 4


def uint32_words(value: int) -> np.ndarray:
    """The little-endian 32-bit words of an integer >= 0, as SeedSequence reads its entropy."""
    words = [value % 2**32]
    value //= 2**32
    while value:
        words.append(value % 2**32)
        value //= 2**32
    return np.array(words, dtype=np.uint64)


@numba.njit(**_OPTS)
def _hashmix(value, hash_const):
    value = (value ^ hash_const) & _MASK32
    hash_const = (hash_const * _MULT_A) & _MASK32
    value = (value * hash_const) & _MASK32
    return value ^ (value >> _U16), hash_const


@numba.njit(**_OPTS)
def _mix(x, y):
    result = (_MIX_MULT_L * x - _MIX_MULT_R * y) & _MASK32
    return result ^ (result >> _U16)


@numba.njit(**_OPTS)
def spawned_states(run_entropy, first, n, out):
    """``out[k]``: the first 2 uint64 words of ``SeedSequence(e, spawn_key=(first + k,))``.

    ``run_entropy`` holds the root entropy's 32-bit words (:func:`uint32_words`), padded with
    zeros to at least :data:`POOL_SIZE` words; ``first + k`` < 2**32. The same words as numpy's
    ``SeedSequence.generate_state(2, np.uint64)`` of the children of ``spawn``.
    """
    n_run = run_entropy.shape[0]
    entropy = np.zeros(n_run + 1, dtype=np.uint64)
    pool = np.zeros(POOL_SIZE, dtype=np.uint64)
    for i in range(n_run):
        entropy[i] = run_entropy[i]
    for k in range(n):
        entropy[n_run] = np.uint64(first + k)
        hash_const = _INIT_A
        for i in range(POOL_SIZE):
            pool[i], hash_const = _hashmix(entropy[i], hash_const)
        for i_src in range(POOL_SIZE):
            for i_dst in range(POOL_SIZE):
                if i_src != i_dst:
                    value, hash_const = _hashmix(pool[i_src], hash_const)
                    pool[i_dst] = _mix(pool[i_dst], value)
        for i_src in range(POOL_SIZE, n_run + 1):
            for i_dst in range(POOL_SIZE):
                value, hash_const = _hashmix(entropy[i_src], hash_const)
                pool[i_dst] = _mix(pool[i_dst], value)
        hash_const = _INIT_B
        words = np.zeros(4, dtype=np.uint64)
        for i in range(4):
            value = (pool[i % POOL_SIZE] ^ hash_const) & _MASK32
            hash_const = (hash_const * _MULT_B) & _MASK32
            value = (value * hash_const) & _MASK32
            words[i] = value ^ (value >> _U16)
        out[k, 0] = words[0] | (words[1] << _U32)
        out[k, 1] = words[2] | (words[3] << _U32)
