"""Particle-steps per second of the simulator against a straightforward RK4 loop, same process.

Run: python benchmarks/bench_simulator.py [--particles 200] [--steps 20000] [--repeat 3]
Prints, for the full and linear plants (200 particles, dt = 1 ns, Table I at 1.5 Omega_c, SRA3):
the time to compile or load the stepper, particle-steps/s per wall-clock second on numba's
threads (both cores by default) and on one thread, the CPU time per particle-step (which a shared
machine distorts less than the wall clock), and the ratio against a single-trajectory RK4 loop
written the usual way: a Python loop calling the model's CasADi function `lab_dynamics` (numpy
arrays) four times per step. The machine's load average is printed with each figure: on a
shared machine, wall-clock rates scale with the CPU share the benchmark gets. Then the same for the
vectorial field (unclipped paper beam, x polarisation): the simulator's full plant integrates its
polynomial force surrogate; the baseline loop calls the exact plane-wave model. Last, the
time-to-solution of a Fig. 5 sweep (Table I, full plant, 20 runs per rate, the rates of
``studies/paper_fig5_radius_vs_omega.yaml``, ``--fig5-duration`` per run) with ``dt_s="auto"``
against the same sweep at 1 ns, in this process, with the survival fractions and mean radii of
both (matched accuracy: the auto step is the one ``studies/step_convergence.yaml`` verifies); the
last line is ``time-to-solution ratio: <1 ns time / auto time>x``.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numba
import numpy as np
import yaml

from saddlectl import load_model
from saddlectl.simulator.core import auto_step, radial_distance, simulate

ROOT = Path(__file__).resolve().parents[1]


def baseline_rk4(model, omega, dt, n_steps):
    f = model.symbolic.lab_dynamics
    s = model.equilibrium_state + np.array([1e-8, 1e-8, 1e-8, 0, 0, 0])
    zero = np.zeros(3)
    t0 = time.perf_counter()
    for n in range(n_steps):
        t = n * dt
        k1 = np.asarray(f(s, omega * t, zero)).ravel()
        k2 = np.asarray(f(s + 0.5 * dt * k1, omega * (t + dt / 2), zero)).ravel()
        k3 = np.asarray(f(s + 0.5 * dt * k2, omega * (t + dt / 2), zero)).ravel()
        k4 = np.asarray(f(s + dt * k3, omega * (t + dt), zero)).ravel()
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return n_steps / (time.perf_counter() - t0)


def load() -> str:
    return "load " + " ".join(f"{v:.2f}" for v in os.getloadavg())


def measure(model, plant, omega, dt, particles, steps, repeat):
    """Best (wall rate, CPU seconds per particle-step) over ``repeat`` runs."""
    best = (0.0, np.inf)
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        simulate(model, omega=omega, duration_s=steps * dt, dt_s=dt, n_particles=particles, seed=1,
                 plant=plant, save_every=1000)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        best = (max(best[0], particles * steps / wall), min(best[1], cpu / (particles * steps)))
    return best


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--particles", type=int, default=200)
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--fig5-duration", type=float, default=1e-3, help="seconds per run")
    args = parser.parse_args()
    model = load_model(ROOT / "models" / "paper_table1.yaml")
    omega = 1.5 * model.omega_c_closed_form()
    dt = 1e-9
    base = baseline_rk4(model, omega, dt, 3000)
    print(f"baseline (numpy/CasADi RK4, 1 trajectory): {base:.3g} particle-steps/s ({load()})")
    threads = numba.get_num_threads()
    for plant in ("full", "linear"):
        t0 = time.perf_counter()
        simulate(model, omega=omega, duration_s=10 * dt, dt_s=dt, n_particles=2, seed=0,
                 plant=plant)  # compile (or load from the kernel cache)
        print(f"{plant:>6} plant: stepper compiled or loaded in {time.perf_counter() - t0:.1f} s")
        for n in (threads, 1):
            numba.set_num_threads(n)
            rate, cpu = measure(model, plant, omega, dt, args.particles, args.steps, args.repeat)
            print(f"{plant:>6} plant, {args.particles} particles, SRA3, {n} thread(s): "
                  f"{rate:.3g} particle-steps/s = {rate / base:.0f} x baseline; "
                  f"CPU {cpu * 1e9:.0f} ns/particle-step ({load()})")
        numba.set_num_threads(threads)
    vectorial(args, dt, threads)
    fig5_time_to_solution(args.fig5_duration)


def vectorial(args, dt, threads):
    """The vectorial field: surrogate plant against an RK4 loop over the exact plane-wave model."""
    model = load_model(ROOT / "models" / "paper_table1.yaml", {
        "beam.focusing.model": "vectorial", "beam.focusing.filling_factor": 1.0,
        "beam.focusing.aperture": False, "forces.scattering": False})
    omega = 1.5 * model.omega_c_closed_form()
    base = baseline_rk4(model, omega, dt, 100)
    print(f"vectorial baseline (exact plane waves, RK4, 1 trajectory): {base:.3g} particle-steps/s "
          f"({load()})")
    t0 = time.perf_counter()
    simulate(model, omega=omega, duration_s=10 * dt, dt_s=dt, n_particles=2, seed=0)
    print(f"vectorial full plant: surrogate fitted and stepper compiled or loaded in "
          f"{time.perf_counter() - t0:.1f} s")
    for n in (threads, 1):
        numba.set_num_threads(n)
        rate, cpu = measure(model, "full", omega, dt, args.particles, args.steps, args.repeat)
        print(f"vectorial full plant (force surrogate), {args.particles} particles, SRA3, {n} "
              f"thread(s): {rate:.3g} particle-steps/s = {rate / base:.0f} x baseline; "
              f"CPU {cpu * 1e9:.0f} ns/particle-step ({load()})")
    numba.set_num_threads(threads)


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


def fig5_time_to_solution(duration_s: float):
    """The Fig. 5 sweep at 1 ns against dt_s="auto" (module docstring); prints the ratio last."""
    model = load_model(ROOT / "models" / "paper_table1.yaml")
    simulate(model, omega=model.omega_c_closed_form(), duration_s=1e-8, dt_s=1e-9, n_particles=2,
             seed=0)  # compiled
    fine = fig5_sweep(model, duration_s, 1e-9)
    auto = fig5_sweep(model, duration_s, "auto")
    print(f"Fig. 5 sweep ({duration_s * 1e3:g} ms per run, 20 runs per rate, full plant): 1 ns "
          f"{fine[0]:.1f} s, dt auto {auto[0]:.1f} s ({load()})")
    print(f"  survival 1 ns:   {np.array2string(fine[1], precision=2)}")
    print(f"  survival auto:   {np.array2string(auto[1], precision=2)}")
    print(f"  <r> / <r>(1 ns): {np.array2string(auto[2] / fine[2], precision=4)}")
    print(f"time-to-solution ratio: {fine[0] / auto[0]:.1f}x")


if __name__ == "__main__":
    main()
