"""Time per QP of the parametrised MPC against rebuilding the cvxpy problem at every solve.

Run: python benchmarks/bench_mpc.py [--particles 20] [--duration-us 2] [--horizon 20]

Closed loop on the simulator (``models/paper_feedback.yaml``, linear plant, dt = 2 ns, controller at
10 MHz): Omega stops linearly from 1.5 Omega_c over the run, feedback throughout, force limit
2e-15 N (active on part of the samples), initial state the stationary LQG state at 1.5 Omega_c.
The same run (same seeds) is done twice in this process, with :class:`MpcController` updating the
parameters of one DPP problem (cached canonicalisation, Clarabel data update) and with
``rebuild=True`` (a new problem with constant data per solve). Each solve's wall-clock time
covers problem construction or parameter update plus ``Problem.solve``; the report gives the
median per solve, the controller time per sample and the ratio. The machine's load average is
printed (on a shared machine, wall-clock times scale with the CPU share the benchmark gets).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from saddlectl import load_model
from saddlectl.control import mpc
from saddlectl.protocols.gaussian import LinearGaussianModel
from saddlectl.protocols.protocol import Protocol
from saddlectl.simulator.core import simulate

ROOT = Path(__file__).resolve().parents[1]
FS = 10e6
DT = 2e-9
FORCE_LIMIT_N = 2e-15


def run(n_particles: int, duration_s: float, rebuild: bool, horizon: int = 20) -> dict:
    """One closed-loop simulation; median solve time [s], solves, statuses and saturation."""
    lgm = LinearGaussianModel(load_model(ROOT / "models" / "paper_feedback.yaml"))
    omega0 = 1.5 * lgm.model.omega_c_closed_form()
    protocol = Protocol(np.array([0.0, duration_s]), np.array([omega0, 0.0]),
                        omega_max_rad_s=2 * omega0, slew_limit_rad_s2=omega0 / duration_s,
                        feedback_windows_s=((0.0, duration_s),))
    cov0 = lgm.initial_covariance(omega0, kind="lqg")
    settings = mpc.MpcSettings(sample_rate_hz=FS, horizon=horizon, force_limit_N=FORCE_LIMIT_N,
                               position_limit_m=1e-9)
    ctrl = mpc.MpcController(lgm, protocol, settings, n_particles, cov0, rebuild=rebuild)
    t0 = time.perf_counter()
    simulate(lgm.model, omega=protocol.schedule, duration_s=duration_s, dt_s=DT,
             n_particles=n_particles, seed=1, plant="linear", save_every=round(1 / (FS * DT)),
             initial=lgm.sample_initial_states(cov0, n_particles, seed=2), controller=ctrl,
             sample_rate_hz=FS)
    wall = time.perf_counter() - t0
    times = np.asarray(ctrl.solve_times_s)
    return {"median_solve_s": float(np.median(times)), "solves": int(times.size),
            "controller_s_per_sample": float(times.sum() / round(duration_s * FS)),
            "wall_s": wall, "statuses": dict(ctrl.statuses),
            "active_force_fraction": ctrl.active_force_fraction}


def load() -> str:
    return "load " + " ".join(f"{v:.2f}" for v in os.getloadavg())


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--particles", type=int, default=20)
    parser.add_argument("--duration-us", type=float, default=2.0)
    parser.add_argument("--horizon", type=int, default=20)
    args = parser.parse_args()
    run(2, 2e-7, rebuild=False, horizon=args.horizon)  # warm up: model, kernels, cvxpy imports
    results = {}
    for name, rebuild in (("parametrised", False), ("rebuild", True)):
        res = run(args.particles, args.duration_us * 1e-6, rebuild, args.horizon)
        results[name] = res
        print(f"{name:>12}: {res['solves']} solves, median {res['median_solve_s'] * 1e3:.2f} ms/solve, "
              f"{res['controller_s_per_sample'] * 1e3:.1f} ms controller time per sample "
              f"({args.particles} particles), run {res['wall_s']:.1f} s, statuses {res['statuses']}, "
              f"{res['active_force_fraction']:.1%} of the inputs at the force limit ({load()})")
    ratio = results["rebuild"]["median_solve_s"] / results["parametrised"]["median_solve_s"]
    print(f"rebuild / parametrised median time per solve: {ratio:.1f} x (horizon {args.horizon})")


if __name__ == "__main__":
    main()
