"""Benchmark: numba kernel generated from a CasADi gradient vs CasADi's own batched evaluation.

The function is the gradient (with respect to the 3-D position) of a rotating-saddle-like optical
potential: three elliptical, astigmatic Gaussian beams, rotated by the angle ``Omega * t``. Its SX
graph has about 300 instructions. Each evaluator computes it at ``N`` random points::

    PYTHONPATH=. python benchmarks/bench_codegen.py [N]

Printed: instructions, one-off compile time, evaluations per second (per wall-clock second and per
CPU second, best of a few runs) of the numba kernel (parallel ``prange`` batch and serial loop) and
of ``func.map(N)`` (serial and 2 threads), and the ratios. The results are
checked against each other to 1e-12 relative.
"""

from __future__ import annotations

import os
import sys
import time

import casadi as ca
import numpy as np

from saddlectl.symbolic.numba_codegen import numba_kernel, vectorized


def saddle_gradient() -> ca.Function:
    """Gradient of a three-beam rotating potential, ``grad(q, p) -> dU/dq`` (3x1)."""
    q = ca.SX.sym("q", 3)
    p = ca.SX.sym("p", 7)  # t, Omega, w0, zR, eps, depth, polarisation angle
    t, omega, w0, z_r, eps, depth, pol = (p[i] for i in range(7))
    x, y, z = q[0], q[1], q[2]
    u = 0
    for k, (sign, dz) in enumerate(((1, 0.0), (-1, 0.1), (1, -0.1))):
        ang = omega * t + k * ca.pi / 2 + pol
        c, s = ca.cos(ang), ca.sin(ang)
        xr = c * x + s * y
        yr = -s * x + c * y
        zz = z - dz * z_r
        wx2 = w0**2 * (1 + (zz / z_r) ** 2) * (1 + sign * eps)
        wy2 = w0**2 * (1 + ((zz + 0.05 * z_r) / z_r) ** 2) * (1 - sign * eps)
        gouy = ca.atan(zz / z_r)
        u += (
            -depth
            * w0**2
            / ca.sqrt(wx2 * wy2)
            * ca.exp(-2 * xr**2 / wx2 - 2 * yr**2 / wy2)
            * (1 + 0.1 * ca.cos(2 * gouy) * ca.tanh(xr * yr / w0**2))
        )
    return ca.Function("saddle_grad", [q, p], [ca.gradient(u, q)], ["q", "p"], ["dU_dq"])


def _rate(fn, n: int, repeat: int = 3) -> tuple[float, float]:
    """Best evaluations per second over ``repeat`` runs: (per wall second, per CPU second)."""
    wall = cpu = np.inf
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return n / wall, n / cpu


def main(n: int = 1_000_000) -> None:
    func = saddle_gradient()
    rng = np.random.default_rng(0)
    q = rng.normal(scale=0.5e-6, size=(n, 3))
    p = np.array([0.3, 2 * np.pi * 1e3, 1e-6, 3e-6, 0.2, 1.0, 0.1])
    print(f"function {func.name()!r}: {func.n_instructions()} instructions, {n} points")

    t0 = time.perf_counter()
    kernel = numba_kernel(func)
    par = vectorized(func)
    ser = vectorized(func, parallel=False)
    par(q[:2], p)
    ser(q[:2], p)
    print(f"codegen + compile (or cache load): {time.perf_counter() - t0:.2f} s")

    out = {}
    r_par = _rate(lambda: out.__setitem__("par", par(q, p)[0]), n)
    r_ser = _rate(lambda: out.__setitem__("ser", ser(q, p)[0]), n)

    mapped = func.map(n)
    q_dm, p_dm = ca.DM(q.T), ca.DM(p)  # map broadcasts an input given at its original size
    r_map = _rate(lambda: out.__setitem__("map", np.asarray(mapped(q_dm, p_dm)).T), n, repeat=2)
    mapped_thr = func.map(n, "thread", 2)
    r_thr = _rate(lambda: out.__setitem__("thr", np.asarray(mapped_thr(q_dm, p_dm)).T), n, 2)

    scale = np.max(np.abs(out["map"]))
    for key in ("par", "ser", "thr"):
        err = np.max(np.abs(out[key] - out["map"])) / scale
        assert err < 1e-12, (key, err)
    _ = kernel  # the per-point kernel is what the simulator calls from njit code

    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; M evaluations/s:")
    print("                        per wall s   per CPU s")
    for label, (wall, cpu) in (
        ("numba prange batch", r_par),
        ("numba serial loop", r_ser),
        ("casadi map(N) serial", r_map),
        ("casadi map(N) thread x2", r_thr),
    ):
        print(f"{label:24s}{wall / 1e6:10.2f}  {cpu / 1e6:10.2f}")
    print(f"ratio numba serial / casadi serial (per CPU s): {r_ser[1] / r_map[1]:5.1f}")
    print(f"ratio numba prange / casadi thread (per wall s): {r_par[0] / r_thr[0]:5.1f}")


if __name__ == "__main__":
    main(int(float(sys.argv[1])) if len(sys.argv) > 1 else 1_000_000)
