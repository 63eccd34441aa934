"""Reference C of the bit-true periodic LQG, its test vectors and ROM images (``export-gains --format c``).

Input: the integer tables of a fixed-point controller (a ``FixedPointLqg`` of the control layer,
read through its attributes), its float matrices, a recorded run (ADC words in, DAC words out) and
the manifest entries of the caller. Output, in one folder:

* ``saddlectl_lqg.h`` / ``saddlectl_lqg.c``: ``int saddlectl_lqg_step(saddlectl_lqg_state *st,
  int phase, const int32_t adc[3], int32_t dac[3])`` (integer arithmetic exactly as the Python
  reference: int64 accumulator, right shift with the stated rounding, saturation; returns the
  number of saturated words) and ``void saddlectl_lqg_step_double(double s[], int phase,
  const double y_m[3], double force_N[3])`` (the float design, SI);
* ``test_vectors.csv``: ``k, phase, adc_x, adc_y, adc_z, dac_x, dac_y, dac_z`` per sample of a
  simulated run, from the zero state at k = 0;
* ``rom/G_s.mem``, ``rom/G_v.mem``: the coefficient tables (:mod:`saddlectl.io.rom_images`);
* ``check.c`` and a ``Makefile`` whose ``check`` target builds with ``-Wall -Wextra -Werror`` and
  exits 0 only if the integer step reproduces every DAC word and the double step is within the
  stated tolerance [counts];
* ``manifest.json``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from saddlectl.io.output_folder import write_files
from saddlectl.io.rom_images import mem_image

__all__ = ["C_LQG_FILES", "double_step", "write_c_lqg"]

#: the files :func:`write_c_lqg` writes, in this order
C_LQG_FILES = ("saddlectl_lqg.h", "saddlectl_lqg.c", "check.c", "Makefile", "test_vectors.csv",
               "rom/G_s.mem", "rom/G_v.mem", "manifest.json")

_HEADER = """/* saddlectl periodic LQG, from `saddlectl export-gains --format c` (see manifest.json). */
#ifndef SADDLECTL_LQG_H
#define SADDLECTL_LQG_H

#include <stdint.h>

#define SADDLECTL_LQG_PHASES {n}          /* phase = k mod PHASES, k = t fs */
#define SADDLECTL_LQG_NSTATE {nc}         /* controller state words */
#define SADDLECTL_LQG_DELAY {delay}           /* loop latency [samples] designed for */
#define SADDLECTL_LQG_SAMPLE_RATE_HZ {fs!r}

typedef struct {{
    int64_t s[SADDLECTL_LQG_NSTATE];  /* state words (see manifest.json: state LSBs) */
}} saddlectl_lqg_state;

/* Zero state (the state at k = 0 of test_vectors.csv). */
void saddlectl_lqg_reset(saddlectl_lqg_state *st);

/* Integer step of sample k (phase = k mod PHASES): ADC words in, DAC words out; the DAC word
   computed at k is applied from sample k + DELAY on. Returns the number of saturated words. */
int saddlectl_lqg_step(saddlectl_lqg_state *st, int phase, const int32_t adc[3], int32_t dac[3]);

/* The float design: y_m lab position relative to the equilibrium [m], force_N [N], s in SI. */
void saddlectl_lqg_step_double(double s[SADDLECTL_LQG_NSTATE], int phase, const double y_m[3],
                               double force_N[3]);

#endif
"""

_SOURCE = r"""/* saddlectl periodic LQG, from `saddlectl export-gains --format c` (see manifest.json). */
#include "saddlectl_lqg.h"

#define NC_ SADDLECTL_LQG_NSTATE
#define NIN_ (SADDLECTL_LQG_NSTATE + 3)
#define NP_ SADDLECTL_LQG_PHASES
#define SHIFT_S_ {shift_s}
#define SHIFT_V_ {shift_v}
#define STATE_BITS_ {state_bits}
#define DAC_BITS_ {dac_bits}
#define CONVERGENT_ {convergent}

static const {ctype} G_S[NP_][NC_][NIN_] = {g_s};
static const {ctype} G_V[NP_][3][NIN_] = {g_v};
static const double A_S[NP_][NC_][NIN_] = {a_s};
static const double A_V[NP_][3][NIN_] = {a_v};

/* acc / 2^sh rounded (ties away from zero, or to even when CONVERGENT_) */
static int64_t round_shift(int64_t acc, int sh)
{{
    const int64_t half = (int64_t)1 << (sh - 1);
    const int64_t mag = acc < 0 ? -acc : acc;
    int64_t q = (mag + half) >> sh;
    if (CONVERGENT_ && (mag & (((int64_t)1 << sh) - 1)) == half && (q & 1)) q -= 1;
    return acc < 0 ? -q : q;
}}

static int64_t saturate(int64_t v, int bits, int *events)
{{
    const int64_t hi = ((int64_t)1 << (bits - 1)) - 1;
    if (v > hi) {{ ++*events; return hi; }}
    if (v < -hi) {{ ++*events; return -hi; }}
    return v;
}}

void saddlectl_lqg_reset(saddlectl_lqg_state *st)
{{
    int i;
    for (i = 0; i < NC_; ++i) st->s[i] = 0;
}}

int saddlectl_lqg_step(saddlectl_lqg_state *st, int phase, const int32_t adc[3], int32_t dac[3])
{{
    int64_t w[NIN_];
    int64_t next[NC_];
    int i, j, events = 0;
    for (j = 0; j < NC_; ++j) w[j] = st->s[j];
    for (j = 0; j < 3; ++j) w[NC_ + j] = adc[j];
    for (i = 0; i < 3; ++i) {{
        int64_t acc = 0;
        for (j = 0; j < NIN_; ++j) acc += (int64_t)G_V[phase][i][j] * w[j];
        dac[i] = (int32_t)saturate(round_shift(acc, SHIFT_V_), DAC_BITS_, &events);
    }}
    for (i = 0; i < NC_; ++i) {{
        int64_t acc = 0;
        for (j = 0; j < NIN_; ++j) acc += (int64_t)G_S[phase][i][j] * w[j];
        next[i] = saturate(round_shift(acc, SHIFT_S_), STATE_BITS_, &events);
    }}
    if (SADDLECTL_LQG_DELAY > 0)  /* the buffer holds the DAC words sent */
        for (i = 0; i < 3; ++i) next[NC_ - 3 + i] = dac[i];
    for (i = 0; i < NC_; ++i) st->s[i] = next[i];
    return events;
}}

void saddlectl_lqg_step_double(double s[SADDLECTL_LQG_NSTATE], int phase, const double y_m[3],
                               double force_N[3])
{{
    double w[NIN_];
    int i, j;
    for (j = 0; j < NC_; ++j) w[j] = s[j];
    for (j = 0; j < 3; ++j) w[NC_ + j] = y_m[j];
    for (i = 0; i < 3; ++i) {{
        double acc = 0.0;
        for (j = 0; j < NIN_; ++j) acc += A_V[phase][i][j] * w[j];
        force_N[i] = acc;
    }}
    for (i = 0; i < NC_; ++i) {{
        double acc = 0.0;
        for (j = 0; j < NIN_; ++j) acc += A_S[phase][i][j] * w[j];
        s[i] = acc;
    }}
}}
"""

_CHECK = r"""/* Replays test_vectors.csv through both steps; exit 0 only if the integer step is bit true and
   the double step within TOL_COUNTS DAC counts. */
#include <math.h>
#include <stdio.h>

#include "saddlectl_lqg.h"

static const double LSB_Y_M[3] = {{{lsb_y}}};
static const double LSB_V_N[3] = {{{lsb_v}}};
#define TOL_COUNTS {tol!r}

int main(void)
{{
    FILE *f = fopen("test_vectors.csv", "r");
    char line[512];
    saddlectl_lqg_state st;
    double s[SADDLECTL_LQG_NSTATE] = {{0}};
    long k, rows = 0, bad_int = 0, bad_double = 0;
    int phase, i;
    double worst = 0.0;
    if (!f) {{ fprintf(stderr, "cannot open test_vectors.csv\n"); return 2; }}
    saddlectl_lqg_reset(&st);
    if (!fgets(line, sizeof line, f)) {{ fclose(f); return 2; }}  /* header */
    while (fgets(line, sizeof line, f)) {{
        int adc_i[3], dac_i[3];
        int32_t adc[3], dac[3];
        double y[3], force[3];
        if (sscanf(line, "%ld,%d,%d,%d,%d,%d,%d,%d", &k, &phase, &adc_i[0], &adc_i[1], &adc_i[2],
                   &dac_i[0], &dac_i[1], &dac_i[2]) != 8) {{ fclose(f); return 2; }}
        for (i = 0; i < 3; ++i) {{ adc[i] = adc_i[i]; y[i] = adc_i[i] * LSB_Y_M[i]; }}
        saddlectl_lqg_step(&st, phase, adc, dac);
        saddlectl_lqg_step_double(s, phase, y, force);
        for (i = 0; i < 3; ++i) {{
            double dev = fabs(force[i] / LSB_V_N[i] - dac_i[i]);
            if (dac[i] != dac_i[i]) ++bad_int;
            if (dev > worst) worst = dev;
            if (!(dev <= TOL_COUNTS)) ++bad_double;
        }}
        ++rows;
    }}
    fclose(f);
    printf("%ld samples: %ld integer words differ, double step within %.3g counts (tolerance %g)\n",
           rows, bad_int, worst, TOL_COUNTS);
    return (rows > 0 && bad_int == 0 && bad_double == 0) ? 0 : 1;
}}
"""

_MAKEFILE = """# saddlectl periodic LQG: `make check` builds and replays the test vectors (manifest.json).
CC ?= cc
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror

check: lqg_check
\t./lqg_check

lqg_check: saddlectl_lqg.c check.c saddlectl_lqg.h
\t$(CC) $(CFLAGS) -o $@ saddlectl_lqg.c check.c -lm

clean:
\trm -f lqg_check

.PHONY: check clean
"""


def _c_ints(values: np.ndarray) -> str:
    if values.ndim == 1:
        return "{" + ", ".join(str(int(v)) for v in values) + "}"
    return "{" + ",\n".join(_c_ints(v) for v in values) + "}"


def _c_doubles(values: np.ndarray) -> str:
    if values.ndim == 1:
        return "{" + ", ".join(repr(float(v)) for v in values) + "}"
    return "{" + ",\n".join(_c_doubles(v) for v in values) + "}"


def double_step(a_s: np.ndarray, a_v: np.ndarray, phases: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    """Forces [N] (n, 3) of the float controller [s+; v] = [A_S; A_V] [s; y] from s = 0.

    ``a_s`` (N, n_c, n_c + 3), ``a_v`` (N, 3, n_c + 3) in SI; ``y_m`` (n, 3) [m].
    """
    s = np.zeros(a_s.shape[1])
    out = np.empty((len(phases), 3))
    for row, (p, y) in enumerate(zip(phases, y_m, strict=True)):
        w = np.concatenate([s, y])
        out[row] = a_v[p] @ w
        s = a_s[p] @ w
    return out


def write_c_lqg(out_dir: str | Path, tables: Any, *, a_s: np.ndarray, a_v: np.ndarray,
                vectors: np.ndarray, tolerance_counts: float, manifest: dict) -> list[Path]:
    """Write the folder of the module docstring.

    Parameters
    ----------
    out_dir : str or Path
        A writable folder (checked by the caller).
    tables : FixedPointLqg
        Integer tables, shifts, word lengths, LSBs (read as attributes).
    a_s, a_v : ndarray
        The float design's [A_c B_c] and [C_c D_c] per phase (SI), for the double step.
    vectors : ndarray of int (n, 8)
        Rows ``k, phase, adc (3), dac (3)``.
    tolerance_counts : float
        Largest accepted deviation of the double step from the DAC words [counts].
    manifest : dict
        Entries of ``manifest.json`` (JSON-able); the ROM descriptions are added here.

    Returns
    -------
    list of Path
    """
    coefficient_bits = 1 + tables.int_bits + tables.frac_bits
    ctype = "int32_t" if coefficient_bits <= 32 else "int64_t"
    n, nc = tables.q_s.shape[0], tables.q_s.shape[1]
    header = _HEADER.format(n=n, nc=nc, delay=tables.design.delay_samples,
                            fs=float(tables.design.plant.sample_rate_hz))
    source = _SOURCE.format(shift_s=tables.shift_s, shift_v=tables.shift_v,
                            state_bits=tables.state_bits, dac_bits=tables.dac_bits,
                            convergent=int(tables.rounding == "convergent"), ctype=ctype,
                            g_s=_c_ints(tables.q_s), g_v=_c_ints(tables.q_v),
                            a_s=_c_doubles(a_s), a_v=_c_doubles(a_v))
    check = _CHECK.format(lsb_y=", ".join(repr(float(v)) for v in tables.lsb_y_m),
                          lsb_v=", ".join(repr(float(v)) for v in tables.lsb_v_N),
                          tol=float(tolerance_counts))
    csv = "k,phase,adc_x,adc_y,adc_z,dac_x,dac_y,dac_z\n" + "".join(
        ",".join(str(int(v)) for v in row) + "\n" for row in vectors)
    roms = {}
    for name, table, rows in (("G_s", tables.q_s, nc), ("G_v", tables.q_v, 3)):
        roms[name] = {"file": f"rom/{name}.mem", "word_bits": coefficient_bits,
                      "depth": int(table.size), "shape": list(table.shape),
                      "address": f"(phase * {rows} + row) * {nc + 3} + col",
                      "format": f"Q{tables.int_bits}.{tables.frac_bits} two's complement hex",
                      "shift": int(tables.shift_s if name == "G_s" else tables.shift_v)}
    full = {**manifest, "rom": roms, "double_step_tolerance_counts": float(tolerance_counts)}
    files = {"saddlectl_lqg.h": header, "saddlectl_lqg.c": source, "check.c": check,
             "Makefile": _MAKEFILE, "test_vectors.csv": csv,
             "rom/G_s.mem": mem_image(tables.q_s, coefficient_bits),
             "rom/G_v.mem": mem_image(tables.q_v, coefficient_bits),
             "manifest.json": json.dumps(full, indent=2) + "\n"}
    folder = Path(out_dir)
    (folder / "rom").mkdir(parents=True, exist_ok=True)
    write_files(folder, files)
    return [folder / name for name in C_LQG_FILES]
