"""Particle-steps per second of the simulator against a straightforward RK4 loop, same process.

Run: python benchmarks/bench_simulator.py [--particles 200] [--steps 20000]
Prints particle-steps/s for the full and linear plants (200 particles, dt = 1 ns, Table I at
1.5 Omega_c) and the ratio against a single-trajectory RK4 loop written the usual way: a Python
loop calling the model's CasADi function `lab_dynamics` (numpy arrays) four times per step.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from saddlectl import load_model
from saddlectl.simulate.core import simulate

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


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--particles", type=int, default=200)
    parser.add_argument("--steps", type=int, default=20000)
    args = parser.parse_args()
    model = load_model(ROOT / "models" / "paper_table1.yaml")
    omega = 1.5 * model.omega_c_closed_form()
    dt = 1e-9
    base = baseline_rk4(model, omega, dt, 3000)
    print(f"baseline (numpy/CasADi RK4, 1 trajectory): {base:.3g} particle-steps/s")
    for plant in ("full", "linear"):
        simulate(model, omega=omega, duration_s=10 * dt, dt_s=dt, n_particles=2, seed=0,
                 plant=plant)  # compile (or load from the kernel cache)
        t0 = time.perf_counter()
        simulate(model, omega=omega, duration_s=args.steps * dt, dt_s=dt,
                 n_particles=args.particles, seed=1, plant=plant, save_every=1000)
        rate = args.particles * args.steps / (time.perf_counter() - t0)
        print(f"{plant:>6} plant, {args.particles} particles, SRA3: {rate:.3g} particle-steps/s "
              f"= {rate / base:.0f} x baseline")


if __name__ == "__main__":
    main()
