"""Fixed-point (Qm.n) versions of a controller design's matrices, with their scaling and errors.

Signals are first scaled by powers of two chosen by a log-domain balancing of ``K`` and ``L``,
``x~ = 2^-e_x x``, ``u~ = 2^-e_u u``, ``y~ = 2^-e_y y`` (integer exponent vectors), so a matrix ``M``
from signal ``c`` to signal ``r`` becomes the dimensionless ``M~ = diag(2^-e_r) M diag(2^e_c)``
(exact in binary floating point). Each matrix then gets one exponent ``s_M`` (the same for all
samples) with ``max |M~| 2^-s_M`` in ``(1/2, 1]``, and is stored as integers in Qm.n::

    q = round(M~ 2^(n - s_M)),      M[i, j] = q[i, j] * 2^(s_M - n) * 2^(e_r[i] - e_c[j]),

so the quantisation error of an entry is at most ``2^(s_M - n - 1) 2^(e_r[i] - e_c[j])`` and the
``m`` integer bits are headroom for the firmware's arithmetic. A common power of two on all
signals leaves every scaled matrix unchanged; the firmware picks it for its signal ranges.

The design is a ``GainDesign`` of the control layer (read through its attributes, not imported).
Whether the quantised controller still stabilises the loop is checked there
(``control.design_check.check_design`` with ``quantized=fixed_point.values``), and the result is
attached to the report with :meth:`FixedPointGains.with_closed_loop`.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from saddlectl.errors import ConfigError
from saddlectl.io.design_dataset import require_gain_design
from saddlectl.io.jsonable import to_jsonable

__all__ = ["FixedPointGains", "QFormat", "parse_q_format", "quantize_design"]


@dataclass(frozen=True)
class QFormat:
    """Signed fixed-point format Qm.n: 1 sign bit, m integer bits, n fractional bits.

    Stored in the smallest of int32 / int64 that holds 1 + m + n bits.
    """

    int_bits: int
    frac_bits: int

    @property
    def bits(self) -> int:
        """Total number of bits, 1 + m + n (sign, integer and fractional bits)."""
        return 1 + self.int_bits + self.frac_bits

    @property
    def word_bits(self) -> int:
        """Bits of the storage word: 32 if the format fits in 32 bits, else 64."""
        return 32 if self.bits <= 32 else 64

    @property
    def dtype(self):
        """numpy type of the stored integers (``int32`` or ``int64``)."""
        return np.int32 if self.word_bits == 32 else np.int64

    @property
    def c_type(self) -> str:
        """C type of the stored integers (``int32_t`` or ``int64_t``)."""
        return f"int{self.word_bits}_t"

    @property
    def q_max(self) -> int:
        """Largest stored integer, 2^(m + n) - 1."""
        return (1 << (self.int_bits + self.frac_bits)) - 1

    @property
    def q_min(self) -> int:
        """Smallest stored integer, -2^(m + n)."""
        return -(1 << (self.int_bits + self.frac_bits))

    def __str__(self) -> str:
        return f"Q{self.int_bits}.{self.frac_bits}"


_Q_RE = re.compile(r"^[Qq](?:(\d+)\.)?(\d+)$")


def parse_q_format(text: str | QFormat) -> QFormat:
    """Parse ``"Qm.n"`` (``"Q3.28"``; ``"Qn"`` means ``Q0.n``, e.g. ``"Q15"``) into a :class:`QFormat`.

    Parameters
    ----------
    text : str or QFormat
        m integer bits and n >= 1 fractional bits, signed, 1 + m + n <= 64 (int32 up to 32 bits,
        int64 above).

    Raises
    ------
    ConfigError
        One line naming the bad value and the expected form.
    """
    if isinstance(text, QFormat):
        return text
    if not isinstance(text, str):
        raise ConfigError(f"--fixed-point: got {text!r}, expected a string Qm.n such as 'Q3.28'")
    match = _Q_RE.match(text.strip())
    if match is None:
        raise ConfigError(f"--fixed-point: cannot parse {text!r}; expected Qm.n with m integer and n "
                          "fractional bits, e.g. 'Q3.28' (signed, 1 + m + n <= 64 bits)")
    m = int(match.group(1) or 0)
    n = int(match.group(2))
    if n < 1:
        raise ConfigError(f"--fixed-point: {text!r} has no fractional bits; expected n >= 1 in Qm.n, "
                          "e.g. 'Q3.28'")
    if 1 + m + n > 64:
        raise ConfigError(f"--fixed-point: {text!r} needs 1 + {m} + {n} = {1 + m + n} bits; at most 64 "
                          "(int64_t) are supported: expected Qm.n with 1 + m + n <= 64, e.g. 'Q3.28'")
    return QFormat(m, n)


@dataclass(frozen=True, eq=False)
class FixedPointGains:
    """Quantised matrices of a design, their scaling and the quantisation report.

    Attributes
    ----------
    q_format : QFormat
    exponents : dict of str to ndarray of int
        ``"state"`` (e_x, n), ``"input"`` (e_u, m), ``"output"`` (e_y, p): signal scaling
        ``x~ = 2^-e_x x``.
    integers : dict of str to ndarray
        ``q`` of each quantised matrix (int32/int64, same shape as the matrix).
    matrix_exponents : dict of str to int
        ``s_M`` of each quantised matrix.
    values : dict of str to ndarray
        The quantised matrices back in SI, ``q 2^(s_M - n) 2^(e_r[i] - e_c[j])``.
    report : dict
        JSON-ready report: scaling, per-matrix errors and ``closed_loop`` {``exact``,
        ``quantised``} with ``stable`` (None until :meth:`with_closed_loop` attached them).
    signals : dict of str to (str, str)
        (row signal, column signal) of each quantised matrix, e.g. ``"K": ("input", "state")``.
    """

    q_format: QFormat
    exponents: dict
    integers: dict
    matrix_exponents: dict
    values: dict
    report: dict = field(repr=False)
    signals: dict = field(default_factory=dict, repr=False)

    def signal_scale(self, name: str) -> np.ndarray:
        """(rows, cols) power-of-two factors 2^(e_r[i] - e_c[j]) of matrix ``name``."""
        row, col = self.signals[name]
        return np.ldexp(1.0, self.exponents[row][:, None] - self.exponents[col][None, :])

    def with_closed_loop(self, exact: dict, quantized: dict) -> FixedPointGains:
        """A copy whose report carries the closed-loop checks of the exact and the quantised controller.

        Parameters
        ----------
        exact, quantized : dict
            ``closed_loop_check`` results of the control layer (``checked``, ``stable``, ``value``,
            eigenvalues or multipliers): the design's own loop and the loop with :attr:`values`.

        Returns
        -------
        FixedPointGains
            ``report["closed_loop"] = {"exact": ..., "quantised": ..., "value_change": ...}``
            (JSON-ready; ``value_change`` in the unit of ``value``, when both were checked) and
            ``report["stable"]`` = the quantised loop's ``stable``.
        """
        closed = {"exact": to_jsonable(dict(exact), nonfinite="string"),
                  "quantised": to_jsonable(dict(quantized), nonfinite="string")}
        if exact.get("checked") and quantized.get("checked"):
            closed["value_change"] = float(quantized["value"] - exact["value"])
        report = {**self.report, "closed_loop": closed, "stable": quantized.get("stable")}
        return dataclasses.replace(self, report=report)
def _log2_magnitudes(stack: np.ndarray) -> np.ndarray:
    mag = np.abs(stack).max(axis=0) if stack.ndim == 3 else np.abs(stack)
    with np.errstate(divide="ignore"):
        return np.where(mag > 0, np.log2(np.where(mag > 0, mag, 1.0)), np.nan)


def _balance_exponents(g: Any) -> dict[str, np.ndarray]:
    """Integer signal exponents e_x, e_u, e_y making K~ and L~ as uniform in magnitude as possible.

    Least squares on log2 magnitudes: log2|K_ij| + e_x[j] - e_u[i] - s_K = 0 and
    log2|L_jl| + e_y[l] - e_x[j] - s_L = 0 over the non-zero entries (max over samples); the two
    gauge freedoms are fixed by mean(e_u) = 0 and mean(e_y) = 0, then rounded.
    """
    n, m, p = g.n_state, g.n_input, g.n_output
    ix, iu, iy, i_sk, i_sl = 0, n, n + m, n + m + p, n + m + p + 1
    rows, rhs = [], []
    for (i, j), v in np.ndenumerate(_log2_magnitudes(g.K)):
        if np.isfinite(v):
            r = np.zeros(i_sl + 1)
            r[ix + j], r[iu + i], r[i_sk] = 1.0, -1.0, -1.0
            rows.append(r)
            rhs.append(-v)
    for (j, col), v in np.ndenumerate(_log2_magnitudes(g.L)):
        if np.isfinite(v):
            r = np.zeros(i_sl + 1)
            r[iy + col], r[ix + j], r[i_sl] = 1.0, -1.0, -1.0
            rows.append(r)
            rhs.append(-v)
    if rows:
        sol = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
    else:
        sol = np.zeros(i_sl + 1)
    e_x, e_u, e_y = sol[ix:iu], sol[iu:iy], sol[iy:i_sk]
    shift = e_u.mean()
    e_x, e_u = e_x - shift, e_u - shift
    e_y = e_y - e_y.mean()
    return {"state": np.rint(e_x).astype(int), "input": np.rint(e_u).astype(int),
            "output": np.rint(e_y).astype(int)}


def _quantise_matrix(value: np.ndarray, scale: np.ndarray, q: QFormat) -> tuple[np.ndarray, int]:
    scaled = value / scale  # exact: scale is a power of two entrywise
    amax = float(np.abs(scaled).max())
    if amax == 0.0:
        return np.zeros(value.shape, q.dtype), 0
    frac, exp2 = math.frexp(amax)  # amax = frac 2^exp2, frac in [1/2, 1)
    s = exp2 - 1 if frac == 0.5 else exp2  # smallest s with amax <= 2^s
    while True:
        ints = np.rint(np.ldexp(scaled, q.frac_bits - s))
        if ints.max() <= q.q_max and ints.min() >= q.q_min:
            return ints.astype(q.dtype), s
        s += 1  # only with m = 0, where +1.0 is not representable


def _error_stats(exact: np.ndarray, quant: np.ndarray, unit_scale: np.ndarray, s: int,
                 q: QFormat, units: np.ndarray) -> dict[str, Any]:
    err = quant - exact
    full_scale = np.ldexp(unit_scale, s)  # SI value of 1.0 in the scaled representation
    rel_fs = np.abs(err) / full_scale
    at = np.unravel_index(int(np.argmax(np.abs(err))), err.shape)
    nonzero = exact != 0
    rel_entry = np.abs(err[nonzero]) / np.abs(exact[nonzero]) if nonzero.any() else np.zeros(1)
    dimless = exact / unit_scale
    norm = float(np.linalg.norm(dimless.ravel()))
    return {
        "matrix_exponent": int(s),
        "max_abs_error": float(np.abs(err).max()),
        "max_abs_error_entry": [int(i) for i in at],
        "max_abs_error_units": str(units[at[-2], at[-1]]),
        "max_rel_error": float(rel_fs.max()),
        "max_rel_error_bound": 2.0 ** (-q.frac_bits - 1),
        "max_error_lsb": float(rel_fs.max() * 2.0**q.frac_bits),
        "max_rel_error_entrywise": float(rel_entry.max()),
        "norm_rel_error": float(np.linalg.norm((err / unit_scale).ravel()) / norm) if norm else 0.0,
        "n_entries_zeroed": int(np.count_nonzero(nonzero & (quant == 0))),
    }


def quantize_design(design: Any, q_format: str | QFormat) -> FixedPointGains:
    """Quantise the controller of a design to Qm.n.

    Quantised are the matrices the controller runs with: ``K`` and ``L`` (all kinds) and, for a
    discrete design, the estimator's ``A_d``, ``B_d``, ``C_d``; continuous models stay in floating
    point (a continuous compensator has to be discretised for firmware anyway). The closed loop with
    the exact plant and the quantised controller is checked by the control layer
    (``control.design_check``) and attached with :meth:`FixedPointGains.with_closed_loop`.

    Scaling (see the module docstring): signal exponents ``e_x, e_u, e_y`` from a log-domain
    balancing of ``K`` and ``L``; per matrix ``s_M`` with ``max|M~| 2^-s_M`` in (1/2, 1];
    ``M[i, j] = q[i, j] 2^(s_M - n) 2^(e_r[i] - e_c[j])``.

    Parameters
    ----------
    design : GainDesign
        A validated design of the control layer (SI matrices).
    q_format : str or QFormat
        e.g. ``"Q3.28"``.

    Returns
    -------
    FixedPointGains
        With ``report``: ``q_format``, ``scaling`` (formula), the exponents, per-matrix errors
        (``max_abs_error`` in the entry's SI unit, ``max_rel_error`` relative to the full scale
        ``2^(s_M) 2^(e_r - e_c)``, at most ``2^-(n+1)``, ``max_rel_error_entrywise``,
        ``norm_rel_error`` of the dimensionless matrix, entries rounded to zero), overall
        ``max_rel_error``, ``n_entries_zeroed`` (nonzero entries rounded to zero, all matrices) and
        ``closed_loop`` / ``stable`` (None until attached).

    Raises
    ------
    ConfigError
        Bad Q format.
    TypeError
        ``design`` is not a GainDesign.
    """
    g = require_gain_design(design, where="quantize_design")
    q = parse_q_format(q_format)
    exponents = _balance_exponents(g)
    names = ["K", "L"] + (["A_d", "B_d", "C_d"] if g.is_discrete else [])
    integers, mexp, values, stats, signals = {}, {}, {}, {}, {}
    for name in names:
        value = getattr(g, name)
        row, col, _ = g.matrix_info(name)
        signals[name] = (row, col)
        unit_scale = np.ldexp(1.0, exponents[row][:, None] - exponents[col][None, :])
        ints, s = _quantise_matrix(value, unit_scale, q)
        quant = np.ldexp(ints.astype(float), s - q.frac_bits) * unit_scale
        integers[name], mexp[name], values[name] = ints, s, quant
        stats[name] = _error_stats(value, quant, unit_scale, s, q, g.entry_units(name))
    report = {
        "q_format": str(q), "int_bits": q.int_bits, "frac_bits": q.frac_bits, "word_bits": q.word_bits,
        "c_type": q.c_type,
        "scaling": ("M[i, j] = q[i, j] * 2^(s_M - frac_bits) * 2^(e_row[i] - e_col[j]); signals scaled as "
                    "x~ = 2^-e_state x, u~ = 2^-e_input u, y~ = 2^-e_output y (SI); max |q| <= 2^frac_bits"),
        "exponents": {k: v.tolist() for k, v in exponents.items()},
        "quantised": names,
        "matrices": stats,
        "max_rel_error": max(s["max_rel_error"] for s in stats.values()),
        "max_rel_error_entrywise": max(s["max_rel_error_entrywise"] for s in stats.values()),
        "n_entries_zeroed": sum(s["n_entries_zeroed"] for s in stats.values()),
        "closed_loop": None,
        "stable": None,
    }
    return FixedPointGains(q, exponents, integers, mexp, values, report, signals)

