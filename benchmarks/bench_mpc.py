"""Time per QP of the condensed ensemble MPC path against the parametrised cvxpy path, same QPs.

Run: python benchmarks/bench_mpc.py [--particles 20] [--duration-us 2] [--horizon 20]
[--daqp-src DIR] (DIR: DAQP's C sources, the csrc folder of ``pip download daqp --no-binary :all:``)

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
``Problem.solve``. The report gives the median and the worst case per solve of every path: the
condensed path split into its certified and constrained (Clarabel) solves, the cvxpy path, DAQP
(``pip install daqp``; a maintained plain-C dual active-set solver, here through its Python call)
on the constrained QPs, and the exported C solver (``export-mpc``: certified path, interior point,
the affine real-time law) timed on the same states, with whether each keeps up with the 10 MHz
sample period. The last line is ``ratio: <median ratio>x worst-case ratio: <worst ratio>x``, cvxpy
over condensed. The machine's load average is printed (wall-clock times scale with the CPU share
the benchmark gets).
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
            "wall_s": wall, "statuses": dict(ctrl.statuses), "solved": solved, "times": times,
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
            "times": np.asarray(ctrl.solve_times_s),
            "mean_solve_s": float(np.mean(ctrl.solve_times_s)), "statuses": dict(ctrl.statuses)}


def load() -> str:
    return "load " + " ".join(f"{v:.2f}" for v in os.getloadavg())


def certified(data: dict, k: int, x0: np.ndarray) -> bool:
    """The certificate of the condensed path (and of the exported C): u* = K x0 feasible."""
    z = x0 / data["state_scale"]
    u = data["K"][k] @ z
    ok = data["force_bound"] is None or np.max(np.abs(u)) <= data["force_bound"]
    if ok and data["position_bound"] is not None:
        ok = np.max(np.abs(data["S"][k] @ u + data["S_x"][k] @ z)) <= data["position_bound"]
    return bool(ok)


def daqp_times(data: dict, solved) -> dict:
    """The constrained QPs solved by DAQP (dual active set, plain C behind a thin Python call).

    z = (u, sigma): 1/2 u'Hu + (F x0)'u + rho 1'sigma + eps/2 |sigma|^2 (eps = 1e-9 mean diag H,
    DAQP needs a positive definite Hessian), |u| <= u_max, |S u + S_x x0| <= p_max + sigma,
    sigma >= 0. Returns the times [s] and the first inputs [N]."""
    import daqp

    times, forces = [], []
    for k, x0, _ in solved:
        z0 = x0 / data["state_scale"]
        h, f = data["H"][k], data["F"][k] @ z0
        nu = h.shape[0]
        s_u, s_x = data["S"][k], data["S_x"][k]
        npos = s_u.shape[0] if data["position_bound"] is not None else 0
        eps = 1e-9 * float(np.mean(np.diag(h)))
        hz = np.zeros((nu + npos, nu + npos))
        hz[:nu, :nu] = h
        hz[nu:, nu:] = eps * np.eye(npos)
        fz = np.concatenate([f, np.full(npos, data["slack_weight"])])
        ub = data["force_bound"] if data["force_bound"] is not None else 1e30
        a = np.vstack([np.hstack([s_u, -np.eye(npos)]), np.hstack([-s_u, -np.eye(npos)])])
        pos = s_x @ z0
        upper = np.concatenate([np.full(nu, ub), np.full(npos, 1e30),
                                data["position_bound"] - pos, data["position_bound"] + pos])
        lower = np.concatenate([np.full(nu, -ub), np.zeros(npos), np.full(2 * npos, -1e30)])
        t0 = time.perf_counter()
        x, _, flag, _ = daqp.solve(hz, fz, a, upper, lower)
        times.append(time.perf_counter() - t0)
        forces.append(np.asarray(x[:3]) * data["force_scale_N"] if flag >= 1 else np.full(3, np.nan))
    return {"times": np.asarray(times), "forces": np.asarray(forces)}


def c_times(data: dict, solved, fs: float, daqp_src=None) -> dict:
    """The exported C solver (interior point), its affine law and (with DAQP's C sources) the
    DAQP build timed on the same states."""
    import tempfile

    from saddlectl.io.mpc_c_export import measure_mpc_c, write_mpc_c

    with tempfile.TemporaryDirectory() as tmp:
        write_mpc_c(tmp, manifest={}, **data)
        ks = np.array([k for k, _, _ in solved])
        xs = np.array([x for _, x, _ in solved])
        return measure_mpc_c(tmp, ks, xs, sample_rate_hz=fs, daqp_dir=daqp_src)


def stats(name: str, times) -> str:
    times = np.asarray(times)
    if times.size == 0:
        return f"{name}: no solves"
    return (f"{name}: {times.size} solves, median {np.median(times) * 1e6:.2f} us, worst "
            f"{np.max(times) * 1e6:.2f} us")


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--particles", type=int, default=20)
    parser.add_argument("--duration-us", type=float, default=2.0)
    parser.add_argument("--horizon", type=int, default=20)
    parser.add_argument("--daqp-src", default=None, metavar="DIR",
                        help="DAQP's C sources (csrc of its sdist): time the exported C with DAQP too")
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
    lgm, protocol, settings, cov0 = setup(duration, args.horizon, "condensed")
    data = mpc.MpcController(lgm, protocol, settings, 1, cov0).condensed_problems()
    cert = np.array([certified(data, k, x) for k, x, _ in new["solved"]])
    times = np.asarray(new["times"])
    print(f"certified fraction of the closed loop's solves: {cert.mean():.1%} (sample period "
          f"{1e6 / FS:.3g} us)")
    print(stats("condensed, certified", times[cert]))
    print(stats("condensed, constrained (Clarabel)", times[~cert]))
    print(stats("cvxpy, all", ref["times"]))
    constrained = [s for s, c in zip(new["solved"], cert, strict=True) if not c]
    try:
        dq = daqp_times(data, constrained)
    except ImportError:
        print("DAQP: not installed (pip install daqp)")
    else:
        diff = [np.max(np.abs(f - s[2])) / FORCE_LIMIT_N for f, s in
                zip(dq["forces"], constrained, strict=True)]
        print(stats("DAQP, constrained", dq["times"])
              + (f", largest first-input difference {np.nanmax(diff):.2e} of the force limit"
                 if diff else ""))
    ct = c_times(data, new["solved"], FS, args.daqp_src)
    if ct["worst_case_solve_s"] is None:
        print(f"exported C: {ct['note']}")
    else:
        for path, worst in ct["worst_case_solve_s"].items():
            print(f"exported C, {path}: {ct['calls'][path]} calls, median "
                  f"{ct['median_solve_s'][path] * 1e6:.2f} us, worst {worst * 1e6:.2f} us "
                  f"(sustains {1 / worst / 1e6:.3g} MHz)")
        print(f"exported C real time at {FS / 1e6:g} MHz: solver {ct['real_time']}, affine law "
              f"{ct['real_time_affine']}")
    worst_ratio = float(np.max(ref["times"]) / np.max(times))
    print(f"ratio: {ref['median_solve_s'] / new['median_solve_s']:.1f}x "
          f"worst-case ratio: {worst_ratio:.1f}x")


if __name__ == "__main__":
    main()
