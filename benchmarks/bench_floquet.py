"""Time of a 100 x 100 Floquet stability map (ellipticity case) against solve_ivp, same process.

Run: python benchmarks/bench_floquet.py [--n 100] [--subset 12] [--repeat 3]

The map is Omega/Omega_c in [0.5, 3] against beam.ellipticity in [0, 0.3] for the paper's Table I
(10 mbar), computed as the study kind does it (:func:`saddlectl.studies.map_tasks.evaluate_column`,
one column per ellipticity, in this process): Fourier series of the CasADi lab-frame Jacobian,
Magnus-6 steps, periodic Schur decomposition.

Baseline, on a random subset of the same grid points: the straightforward approach, scipy
``solve_ivp`` (DOP853) of the variational equation Phi' = A(t) Phi over one period pi/Omega, A(t)
from the CasADi lab-frame Jacobian at theta = Omega t (one call per right-hand-side evaluation), in
the same scaled state y = [r, v / omega_s] as the fast method, then ``eigvals`` of Phi(T).

Accuracy: both are compared with a reference (the fast method with 16x more Magnus steps) by the
largest error of max|multiplier| (what the map records) over the subset; the distance between
all matched multipliers is printed too. The baseline runs at several tolerances; the ratio is
reported at the loosest tolerance whose error is at most the fast map's ("equal accuracy").
Times are the best of ``--repeat`` runs; also prints the load average (the machine may be shared).
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import linear_sum_assignment

from saddlectl import load_model
from saddlectl.linear.lab import linearization
from saddlectl.stability.lab_frame import lab_frame_system
from saddlectl.studies import map_tasks as maps

ROOT = Path(__file__).resolve().parents[1]


def match(a, b) -> float:
    cost = np.abs(np.asarray(a)[:, None] - np.asarray(b)[None, :])
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].max())


def baseline_multipliers(model, omega, ellipticity, rtol):
    """solve_ivp of the 36-dimensional variational equation over one period."""
    lin = linearization(model)
    series = lin.series(ellipticity)
    omega_s = series.rate_scale_rad_s
    s = np.array([1.0, 1.0, 1.0, omega_s, omega_s, omega_s])
    scale = s[None, :] / s[:, None]
    jac = lin.jacobian
    period = math.pi / omega

    def rhs(t, y):
        a = np.asarray(jac(omega * t, 1.0, ellipticity)) * scale
        return (a @ y.reshape(6, 6)).ravel()

    sol = solve_ivp(rhs, (0.0, period), np.eye(6).ravel(), method="DOP853", rtol=rtol,
                    atol=rtol * 1e-3)
    return np.linalg.eigvals(sol.y[:, -1].reshape(6, 6)), sol.nfev


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--n", type=int, default=100, help="grid points per axis")
    parser.add_argument("--subset", type=int, default=12, help="baseline points")
    parser.add_argument("--repeat", type=int, default=3, help="timings are the best of this many")
    args = parser.parse_args()
    model = load_model(ROOT / "models" / "paper_table1.yaml")
    oc = model.omega_c_closed_form()
    ellipticities = np.linspace(0.0, 0.3, args.n)
    ratios = np.linspace(0.5, 3.0, args.n)
    grid = maps.MapGrid(model.setup.model_dump_json(), "beam.ellipticity", "omega_ratio", oc, oc)
    # warm up: TrapModel, Fourier series, numba kernels (loaded from their disk cache)
    maps.evaluate_column(maps.MapColumn(grid, 0.1, (1.0, 2.0)))
    max_abs = np.empty((args.n, args.n))
    fast_total = math.inf
    for _ in range(args.repeat):  # best of the repeats: the machine may be shared
        t0 = time.perf_counter()
        for i, e in enumerate(ellipticities):
            column = maps.evaluate_column(maps.MapColumn(grid, float(e), tuple(ratios)))
            max_abs[i] = column["max_abs_multiplier"]
        fast_total = min(fast_total, time.perf_counter() - t0)
    fast_per_point = fast_total / args.n**2
    print(f"fast map {args.n} x {args.n}: {fast_total:.2f} s, {fast_per_point * 1e3:.3f} ms/point, "
          f"{np.mean(max_abs < 1):.3f} of the points with all multipliers inside the unit circle")

    rng = np.random.default_rng(7)
    index = list(zip(rng.integers(0, args.n, args.subset), rng.integers(0, args.n, args.subset),
                     strict=True))
    reference, fast_err, spectrum_err = [], 0.0, 0.0
    for i, j in index:
        e, r = float(ellipticities[i]), float(ratios[j])
        system = lab_frame_system(model, r * oc, ellipticity=e, frame="lab")
        n_int, sub = system.discretization()
        reference.append(system.floquet(n_intervals=16 * n_int, substeps=sub).multipliers)
        ref_max = np.max(np.abs(reference[-1]))
        fast_err = max(fast_err, abs(max_abs[i, j] - ref_max))
        spectrum_err = max(spectrum_err, match(system.floquet().multipliers, reference[-1]))
    print(f"fast map on the subset: error of max|multiplier| {fast_err:.2e} (all multipliers with "
          f"PeriodicLinearModel.floquet: {spectrum_err:.2e})")

    chosen = None
    for rtol in (1e-6, 1e-8, 1e-10, 1e-12):
        per_point = math.inf
        for _ in range(args.repeat):
            err, spectrum, nfev = 0.0, 0.0, 0
            t = time.perf_counter()
            for (i, j), ref in zip(index, reference, strict=True):
                mult, n = baseline_multipliers(model, float(ratios[j]) * oc, float(ellipticities[i]),
                                               rtol)
                err = max(err, abs(np.max(np.abs(mult)) - np.max(np.abs(ref))))
                spectrum = max(spectrum, match(mult, ref))
                nfev += n
            per_point = min(per_point, (time.perf_counter() - t) / len(index))
        print(f"baseline solve_ivp DOP853 rtol={rtol:.0e}: error of max|multiplier| {err:.2e} "
              f"(all multipliers {spectrum:.2e}), {per_point * 1e3:.1f} ms/point, "
              f"{nfev / len(index):.0f} RHS calls/point")
        if err <= fast_err and chosen is None:
            chosen = (rtol, per_point, err)
    if chosen is None:
        chosen = (rtol, per_point, err)
        print("baseline never reached the fast method's accuracy; using its tightest tolerance")
    rtol, per_point, err = chosen
    load = os.getloadavg()
    print(f"ratio at equal accuracy (baseline rtol={rtol:.0e}, error {err:.1e} <= {fast_err:.1e}): "
          f"{per_point / fast_per_point:.0f} x faster than the baseline per map point "
          f"(load average {load[0]:.1f} on {os.cpu_count()} CPUs)")


if __name__ == "__main__":
    main()
