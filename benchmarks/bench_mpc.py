"""Time per QP of the condensed ensemble MPC path against the parametrised cvxpy path, same QPs.

Run: python benchmarks/bench_mpc.py [--particles 20] [--duration-us 2] [--horizon 20]

Closed loop on the simulator (``models/paper_feedback.yaml``, linear plant, dt = 2 ns, controller at
10 MHz): Omega stops linearly from 1.5 Omega_c over the run, feedback throughout, force limit
2e-15 N and a soft position limit of 1 nm (both active on part of the samples), initial state the
stationary LQG state at 1.5 Omega_c. The run uses the condensed path (``MpcSettings.qp =
"condensed"``: the ensemble's QPs at once, unconstrained optima certified, Clarabel for the
others); every QP it solved (sample k, estimate x0) is then solved again, in the same process, by
the parametrised cvxpy path (``qp="cvxpy"``: one DPP problem, parameters updated, Clarabel), and the
first inputs are compared. A solve's wall-clock time covers everything per QP: in the condensed
path the particle's share of the batch (condensation of the sample's horizon, the certificate) plus
its own Clarabel solve if it needs one; in the cvxpy path the parameter update and
``Problem.solve``. The report gives the median per solve of both and, last, their ratio. The
machine's load average is printed (wall-clock times scale with the CPU share the benchmark gets).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from saddlectl import load_model
from saddlectl.control import mpc
from saddlectl.linear.gaussian import LinearGaussianModel
from saddlectl.protocols.gaussian import initial_covariance
from saddlectl.protocols.protocol import Protocol
from saddlectl.simulator.core import simulate

ROOT = Path(__file__).resolve().parents[1]
FS = 10e6
DT = 2e-9
FORCE_LIMIT_N = 2e-15


def setup(duration_s: float, horizon: int, qp: str):
    """(lgm, protocol, settings, prior covariance) of the benchmark's closed loop."""
    lgm = LinearGaussianModel(load_model(ROOT / "models" / "paper_feedback.yaml"))
    omega0 = 1.5 * lgm.model.omega_c_closed_form()
    protocol = Protocol(np.array([0.0, duration_s]), np.array([omega0, 0.0]),
                        omega_max_rad_s=2 * omega0, slew_limit_rad_s2=omega0 / duration_s,
                        feedback_windows_s=((0.0, duration_s),))
    cov0 = initial_covariance(lgm, omega0, kind="lqg")
    settings = mpc.MpcSettings(sample_rate_hz=FS, horizon=horizon, force_limit_N=FORCE_LIMIT_N,
                               position_limit_m=1e-9, qp=qp)
    return lgm, protocol, settings, cov0


def run(n_particles: int, duration_s: float, qp: str = "condensed", horizon: int = 20) -> dict:
    """One closed-loop simulation; median solve time [s], solves, statuses, the QPs it solved."""
    lgm, protocol, settings, cov0 = setup(duration_s, horizon, qp)
    ctrl = mpc.MpcController(lgm, protocol, settings, n_particles, cov0)
    solved = []
    batch = ctrl.solve_batch

    def recording(k, x0):
        forces = batch(k, x0)
        solved.extend((k, x, f) for x, f in zip(np.atleast_2d(x0), forces, strict=True))
        return forces

    ctrl.solve_batch = recording
    t0 = time.perf_counter()
    simulate(lgm.model, omega=protocol.schedule, duration_s=duration_s, dt_s=DT,
             n_particles=n_particles, seed=1, plant="linear", save_every=round(1 / (FS * DT)),
             initial=lgm.sample_initial_states(cov0, n_particles, seed=2), controller=ctrl,
             sample_rate_hz=FS)
    wall = time.perf_counter() - t0
    times = np.asarray(ctrl.solve_times_s)
    return {"median_solve_s": float(np.median(times)), "solves": int(times.size),
            "mean_solve_s": float(np.mean(times)),
            "controller_s_per_sample": float(times.sum() / round(duration_s * FS)),
            "wall_s": wall, "statuses": dict(ctrl.statuses), "solved": solved,
            "active_force_fraction": ctrl.active_force_fraction}


def reference(solved, duration_s: float, horizon: int) -> dict:
    """The same QPs on the parametrised cvxpy path: median time and the largest input difference."""
    lgm, protocol, settings, cov0 = setup(duration_s, horizon, "cvxpy")
    ctrl = mpc.MpcController(lgm, protocol, settings, 1, cov0)
    worst = 0.0
    for k, x0, force in solved:
        expected = ctrl.solve(k, x0)
        scale = max(np.max(np.abs(expected)), 1e-9 * FORCE_LIMIT_N)
        worst = max(worst, float(np.max(np.abs(force - expected)) / scale))
    return {"median_solve_s": float(np.median(ctrl.solve_times_s)), "worst_relative": worst,
            "mean_solve_s": float(np.mean(ctrl.solve_times_s)), "statuses": dict(ctrl.statuses)}


def load() -> str:
    return "load " + " ".join(f"{v:.2f}" for v in os.getloadavg())


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--particles", type=int, default=20)
    parser.add_argument("--duration-us", type=float, default=2.0)
    parser.add_argument("--horizon", type=int, default=20)
    args = parser.parse_args()
    duration = args.duration_us * 1e-6
    run(2, 2e-7, horizon=args.horizon)  # warm up: model, kernels, imports
    new = run(args.particles, duration, horizon=args.horizon)
    print(f"   condensed: {new['solves']} solves, median {new['median_solve_s'] * 1e6:.1f} us/solve, "
          f"{new['controller_s_per_sample'] * 1e3:.2f} ms controller time per sample "
          f"({args.particles} particles), run {new['wall_s']:.1f} s, statuses {new['statuses']}, "
          f"{new['active_force_fraction']:.1%} of the inputs at the force limit ({load()})")
    ref = reference(new["solved"], duration, args.horizon)
    print(f"cvxpy (parametrised): the same {new['solves']} QPs, median "
          f"{ref['median_solve_s'] * 1e6:.1f} us/solve, statuses {ref['statuses']} ({load()})")
    print(f"largest first-input difference over every solve: {ref['worst_relative']:.2e} relative "
          f"(horizon {args.horizon})")
    print(f"mean time per solve: condensed {new['mean_solve_s'] * 1e6:.1f} us, cvxpy "
          f"{ref['mean_solve_s'] * 1e6:.1f} us, ratio {ref['mean_solve_s'] / new['mean_solve_s']:.1f}x "
          "(the mean carries the solves with active constraints; the median, the certified ones)")
    print(f"ratio: {ref['median_solve_s'] / new['median_solve_s']:.1f}x")


if __name__ == "__main__":
    main()
