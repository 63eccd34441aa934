"""Particle-steps per second of the simulator per core and on all cores, and its limit, same process.

Run: python benchmarks/bench_simulator.py [--work 4e6] [--repeat 5] [--fig5-duration 1e-3]

1. Throughput. For the full and the linear paraxial plants (Table I at 1.5 Omega_c, dt = 1 ns,
   SRA3) and the vectorial field's force surrogate (unclipped paper beam, x polarisation, full
   plant), at 1, 64 and 1000 particles, on 1 thread and on numba's threads (both cores by
   default): particle-steps/s per wall-clock second through :func:`saddlectl.simulate` (the
   Python driver per chunk, the drive's inputs and saving included), the CPU time per
   particle-step and the 2-thread scaling (rate on all threads / rate on one). One and all
   threads alternate in every repetition (``--repeat``, medians), so that a change of the
   machine's load hits both alike; each measurement runs about ``--work`` particle-steps. The
   machine's load average is printed: on a shared machine, wall-clock rates and the scaling
   follow the CPU share the benchmark gets.
2. The limit by operation count. The arithmetic of one particle-step of the paraxial plants,
   counted in the generated stepper (the particle part of the right-hand side per stage, the SRA
   stage sums and update, exp and sqrt calls; the linear plant's shared part per step is left
   out, as it is shared by the particles), priced at this core's rates measured here: a
   vectorised multiply-add chain (the right-hand side's kind of code, IEEE, no FMA), libm's exp
   called per lane, and the stepper's own six normals per lane
   (:func:`saddlectl.simulator.rng.normals`). ``limit`` is the particle-steps/s per core those
   prices allow; the measured per-core rate is given as a fraction of it.
3. A single trajectory (full paraxial plant, 1.5 Omega_c, 1 ns, one thread): record-steps/s of
   one particle through :func:`saddlectl.simulate` against the same record length through
   :func:`saddlectl.simulator.simulate_record` (its default number of independent segments,
   stepped as lanes), by wall clock and by CPU time.
4. Time to solution: a Fig. 5 sweep (Table I, full plant, 20 runs per rate, the rates of
   ``studies/paper_fig5_radius_vs_omega.yaml``, ``--fig5-duration`` per run) with
   ``dt_s="auto"`` against the same sweep at 1 ns, with the survival fractions and mean radii of
   both (matched accuracy: the auto step is the one ``studies/step_convergence.yaml`` verifies).

The last line is ``per-core: <n> M/s, 2-thread scaling: <s>x, time-to-solution ratio: <r>x``:
the full paraxial plant's rate on one thread at 1000 particles [M particle-steps/s], the smallest
2-thread scaling of the full plant from 64 particles up, and the Fig. 5 sweep's time at 1 ns over
its time at ``dt_s="auto"``. The lines before it give the single trajectory's rates, the
vectorial surrogate's CPU time per particle-step at 64 and 1000 particles on one thread, and the
2-thread scaling at 64 particles of the full plant and the surrogate, by wall clock and by CPU
time (2 x the CPU time per particle-step on one thread over that on two: the scaling two free
cores give, which a machine shared with other jobs does not show by wall clock).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import statistics
import time
from pathlib import Path

import numba
import numpy as np
import yaml

from saddlectl import load_model
from saddlectl.simulator import kernels
from saddlectl.simulator.core import auto_step, radial_distance, simulate
from saddlectl.simulator.plant import plant_function
from saddlectl.simulator.records import DEFAULT_SEGMENTS, simulate_record
from saddlectl.simulator.rng import normals

ROOT = Path(__file__).resolve().parents[1]
PARTICLES = (1, 64, 1000)
DT_S = 1e-9


def load() -> str:
    return "load " + " ".join(f"{v:.2f}" for v in os.getloadavg())


def cases():
    """(label, model, plant) of the three benchmarked plants."""
    paraxial = load_model(ROOT / "models" / "paper_table1.yaml")
    vectorial = load_model(ROOT / "models" / "paper_table1.yaml", {
        "beam.focusing.model": "vectorial", "beam.focusing.filling_factor": 1.0,
        "beam.focusing.aperture": False, "forces.scattering": False})
    return [("full", paraxial, "full"), ("linear", paraxial, "linear"),
            ("vectorial surrogate", vectorial, "full")]


def run_once(model, plant, n_particles, n_steps, threads) -> tuple[float, float]:
    """(wall seconds, CPU seconds) of one simulate call on ``threads`` threads."""
    numba.set_num_threads(threads)
    omega = 1.5 * model.omega_c_closed_form()
    w0, c0 = time.perf_counter(), time.process_time()
    simulate(model, omega=omega, duration_s=n_steps * DT_S, dt_s=DT_S, n_particles=n_particles,
             seed=1, plant=plant, save_every=n_steps, technical_noise=False)
    return time.perf_counter() - w0, time.process_time() - c0


def throughput(args, all_threads: int) -> dict:
    """{(label, particles): {threads: (median rate [1/s], median CPU s per particle-step)}}."""
    results = {}
    for label, model, plant in cases():
        t0 = time.perf_counter()
        run_once(model, plant, 2, 10, 1)  # compile or load the stepper (and fit a surrogate)
        print(f"{label}: stepper ready in {time.perf_counter() - t0:.1f} s")
        for n in PARTICLES:
            # (the vectorial surrogate costs about 4x per particle-step; one particle about 8x)
            cost = (4 if label.startswith("vectorial") else 1) * (8 if n == 1 else 1)
            n_steps = max(100, round(args.work / n / cost))
            walls = {1: [], all_threads: []}
            cpus = {1: [], all_threads: []}
            run_once(model, plant, n, min(n_steps, 100), all_threads)
            for _ in range(args.repeat):
                for threads in walls:
                    wall, cpu = run_once(model, plant, n, n_steps, threads)
                    walls[threads].append(wall)
                    cpus[threads].append(cpu)
            work = n * n_steps
            row = {t: (work / statistics.median(walls[t]), statistics.median(cpus[t]) / work)
                   for t in walls}
            results[label, n] = row
            one, many = row[1], row[all_threads]
            print(f"  {label:>19}, {n:>4} particles: 1 thread {one[0] / 1e6:6.2f} M/s "
                  f"({one[1] * 1e9:5.0f} ns CPU/particle-step), {all_threads} threads "
                  f"{many[0] / 1e6:6.2f} M/s ({many[1] * 1e9:5.0f} ns CPU), scaling "
                  f"{many[0] / one[0]:.2f}x ({load()})")
    numba.set_num_threads(all_threads)
    return results


@numba.njit(cache=True, fastmath=False, nogil=True)
def _chain(x, a, b, repeats):
    # 4 independent chains of 32 multiply-adds per lane (not fused: IEEE, no fast-math; the
    # right-hand side has as much parallelism), vectorised over lanes
    for _ in range(repeats):
        for l in range(x.shape[0]):
            v0 = x[l]
            v1 = v0 + 1.0
            v2 = v0 + 2.0
            v3 = v0 + 3.0
            for _ in range(32):
                v0 = v0 * a + b
                v1 = v1 * a + b
                v2 = v2 * a + b
                v3 = v3 * a + b
            x[l] = (v0 + v1) + (v2 + v3)


@numba.njit(cache=True, fastmath=False, nogil=True)
def _exps(x, y, repeats):
    for _ in range(repeats):
        for l in range(x.shape[0]):
            y[l] = math.exp(x[l])


def _rate(func, *args, ops: float) -> float:
    """Operations per second of ``func(*args)`` (median of 5, after a warm-up call)."""
    func(*args)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        func(*args)
        times.append(time.perf_counter() - t0)
    return ops / statistics.median(times)


def core_prices() -> dict:
    """This core's measured rates: flops (vectorised mul/add), exp calls, six-normal lane draws."""
    numba.set_num_threads(1)
    lanes, repeats = 1024, 200
    x = np.full(lanes, 0.5)
    flops = _rate(_chain, x, 0.999, 1e-3, repeats, ops=259.0 * lanes * repeats)
    exps = _rate(_exps, -np.linspace(0.0, 3.0, lanes), np.empty(lanes), repeats,
                 ops=float(lanes * repeats))
    r0 = np.arange(1, lanes + 1, dtype=np.uint64)
    r1 = r0 * np.uint64(7919)
    g, raw, bad = np.empty((6, lanes)), np.empty((6, lanes), np.uint64), np.empty(lanes, np.uint64)

    def draws():
        for _ in range(repeats):
            normals(r0, r1, g, raw, bad)

    lane_draws = _rate(draws, ops=float(lanes * repeats))
    return {"flops": flops, "exp": exps, "normals": lane_draws}


def _count(text: str) -> dict:
    """Arithmetic operations, exp and sqrt calls in generated statements (one per line)."""
    return {"arith": len(re.findall(r" [-+*/] |= -w", text)), "exp": text.count("math.exp("),
            "sqrt": text.count("math.sqrt(w")}


def operation_count(model, plant: str) -> dict:
    """Operations of one particle-step in the generated stepper of a paraxial plant (SRA3)."""
    text, _, _ = kernels.stepper_source(plant_function(model, plant), kernels.SRA3)
    rhs = text[text.index("def _particle_part"):text.index("def blocks")]
    rhs = rhs[rhs.index("for l in range"):]
    step = text[text.index("chi[a, l] ="):text.index("step = step0 + n + 1")]
    step = "\n".join(line for line in step.splitlines()[1:] if "_particle_part" not in line)
    stages = len(kernels.SRA3.c0)
    per_rhs, combine = _count(rhs), _count(step)
    noise = 6  # dW and chi per axis: 2 multiplications, an addition, a division, ...
    return {"arith": stages * per_rhs["arith"] + combine["arith"] + 3 * noise,
            "exp": stages * per_rhs["exp"], "sqrt": stages * per_rhs["sqrt"],
            "rhs_arith": per_rhs["arith"]}


def limits(prices: dict, model) -> dict:
    """{plant: (operation count, limit [particle-steps/s per core])} by operation count."""
    out = {}
    for plant in ("full", "linear"):
        ops = operation_count(model, plant)
        # sqrt is a vector instruction (counted as an operation); exp a libm call per lane
        seconds = ((ops["arith"] + ops["sqrt"]) / prices["flops"] + ops["exp"] / prices["exp"]
                   + 1.0 / prices["normals"])
        out[plant] = (ops, 1.0 / seconds)
    return out


def single_trajectory(args, model) -> dict:
    """{"one lane" | "segments": (median record-steps/s by wall clock, by CPU time)}, one thread."""
    numba.set_num_threads(1)
    omega = 1.5 * model.omega_c_closed_form()
    n_steps = DEFAULT_SEGMENTS * max(100, round(args.work / 8 / DEFAULT_SEGMENTS))
    duration = n_steps * DT_S

    def one_lane():
        simulate(model, omega=omega, duration_s=duration, dt_s=DT_S, n_particles=1, seed=1,
                 save_every=n_steps, technical_noise=False)

    def segments():
        simulate_record(model, omega_rad_s=omega, duration_s=duration, dt_s=DT_S, seed=1,
                        save_every=n_steps // DEFAULT_SEGMENTS, technical_noise=False)

    runs = {"one lane": one_lane, "segments": segments}
    times = {name: ([], []) for name in runs}
    for func in runs.values():
        func()  # compiled, warm
    for _ in range(args.repeat):
        for name, func in runs.items():
            w0, c0 = time.perf_counter(), time.process_time()
            func()
            times[name][0].append(time.perf_counter() - w0)
            times[name][1].append(time.process_time() - c0)
    return {name: (n_steps / statistics.median(w), n_steps / statistics.median(c))
            for name, (w, c) in times.items()}


def fig5_sweep(model, duration_s: float, dt_s) -> tuple[float, np.ndarray, np.ndarray]:
    """(wall time [s], survival fraction, mean radius of the survivors over the last 10 % [m])."""
    ratios = yaml.safe_load((ROOT / "studies" / "paper_fig5_radius_vs_omega.yaml").read_text())[
        "params"]["omega_ratios"]
    omega_c = model.omega_c_closed_form()
    survival, radius = np.zeros(len(ratios)), np.full(len(ratios), np.nan)
    t0 = time.perf_counter()
    for k, ratio in enumerate(ratios):
        step = auto_step(model, ratio * omega_c, duration_s) if dt_s == "auto" else dt_s
        ds = simulate(model, omega=ratio * omega_c, duration_s=duration_s, dt_s=dt_s,
                      n_particles=20, seed=5 + k, save_every=max(1, round(1e-7 / step)))
        kept = ds["survived"].values
        survival[k] = kept.mean()
        if kept.any():
            window = radial_distance(ds).sel(time=slice(0.9 * duration_s, None))
            radius[k] = float(window.isel(particle=np.flatnonzero(kept)).mean())
    return time.perf_counter() - t0, survival, radius


def fig5_time_to_solution(model, duration_s: float) -> float:
    """The Fig. 5 sweep at 1 ns against dt_s="auto" (module docstring); returns the ratio."""
    simulate(model, omega=model.omega_c_closed_form(), duration_s=1e-8, dt_s=1e-9, n_particles=2,
             seed=0)  # compiled
    fine = fig5_sweep(model, duration_s, 1e-9)
    auto = fig5_sweep(model, duration_s, "auto")
    print(f"Fig. 5 sweep ({duration_s * 1e3:g} ms per run, 20 runs per rate, full plant): 1 ns "
          f"{fine[0]:.1f} s, dt auto {auto[0]:.1f} s ({load()})")
    print(f"  survival 1 ns:   {np.array2string(fine[1], precision=2)}")
    print(f"  survival auto:   {np.array2string(auto[1], precision=2)}")
    print(f"  <r> / <r>(1 ns): {np.array2string(auto[2] / fine[2], precision=4)}")
    return fine[0] / auto[0]


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--work", type=float, default=4e6, help="particle-steps per measurement")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--fig5-duration", type=float, default=1e-3, help="seconds per run")
    args = parser.parse_args()
    all_threads = numba.get_num_threads()
    print(f"numba threads: {all_threads}; {load()}")
    rates = throughput(args, all_threads)
    model = load_model(ROOT / "models" / "paper_table1.yaml")
    prices = core_prices()
    numba.set_num_threads(all_threads)
    print(f"core prices: {prices['flops'] / 1e9:.2f} Gflop/s (vectorised mul/add), "
          f"{1e9 / prices['exp']:.1f} ns per exp call, {1e9 / prices['normals']:.1f} ns per six "
          f"normals of a lane ({load()})")
    for plant, (ops, limit) in limits(prices, model).items():
        wall, cpu = rates[plant, PARTICLES[-1]][1]
        print(f"  {plant:>6} plant limit: {ops['arith']} arithmetic operations per particle-step "
              f"({ops['rhs_arith']} per right-hand side), {ops['exp']} exp, {ops['sqrt']} sqrt, "
              f"six normals -> {limit / 1e6:.1f} M/s per core; measured {wall / 1e6:.2f} M/s "
              f"(wall), {1e-6 / cpu:.2f} M/s by CPU time = {1 / cpu / limit:.0%} of it")
    single = single_trajectory(args, model)
    numba.set_num_threads(all_threads)
    print(f"single trajectory (full plant, 1 thread): one lane {single['one lane'][0] / 1e6:.2f} "
          f"M/s ({single['one lane'][1] / 1e6:.2f} by CPU time), simulate_record with "
          f"{DEFAULT_SEGMENTS} segments as lanes {single['segments'][0] / 1e6:.2f} M/s "
          f"({single['segments'][1] / 1e6:.2f} by CPU time) ({load()})")
    for n in PARTICLES[1:]:
        surrogate = rates["vectorial surrogate", n][1]
        print(f"vectorial surrogate, {n} particles, 1 thread: {surrogate[1] * 1e9:.0f} ns CPU per "
              f"particle-step ({1e9 / surrogate[0]:.0f} ns wall)")
    for label in ("full", "vectorial surrogate"):
        one, many = rates[label, 64][1], rates[label, 64][all_threads]
        print(f"{all_threads}-thread scaling at 64 particles, {label}: {many[0] / one[0]:.2f}x by wall "
              f"clock, {all_threads * one[1] / many[1]:.2f}x by CPU time ({all_threads} x CPU per "
              f"particle-step on 1 thread / on {all_threads}: the scaling on {all_threads} free cores)")
    ratio = fig5_time_to_solution(model, args.fig5_duration)
    per_core = rates["full", PARTICLES[-1]][1][0]
    scaling = min(rates["full", n][all_threads][0] / rates["full", n][1][0]
                  for n in PARTICLES if n >= 64)
    print(f"per-core: {per_core / 1e6:.2f} M/s, 2-thread scaling: {scaling:.2f}x, "
          f"time-to-solution ratio: {ratio:.1f}x")


if __name__ == "__main__":
    main()
