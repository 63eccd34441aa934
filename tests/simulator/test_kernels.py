"""The simulator's compiled pieces: staged code generation, ziggurat normals, parametric steppers."""

import itertools

import casadi as ca
import numba
import numpy as np
import pytest
from scipy import stats
from testkit import MODELS

from saddlectl import load_model
from saddlectl.simulator import kernels
from saddlectl.simulator.plant import plant_function
from saddlectl.symbolic import numba_codegen as ncg


def staged_function():
    """Inputs of three "speeds" (p slow, t medium, x fast), divisions by each, constant output."""
    x = ca.SX.sym("x", 3)
    t = ca.SX.sym("t")
    p = ca.SX.sym("p", 2)
    c = ca.cos(t) * p[0] / p[1]
    out = ca.vertcat(ca.exp(-x[0] ** 2 / p[1]) * c + x[1] / (1 + x[2] ** 2),
                     (x[0] + x[1]) / (1 + x[2] ** 2) / 3.0 + ca.sin(t) / p[0], 2.5, c)
    return ca.Function("staged", [x, t, p], [out], {"cse": True})


def run_staged(func, reciprocals, points):
    staged = ncg.staged_source(func, [[2], [1], [0]], ["x[{}]", "t", "p[{}]"],
                               ["hp[{}]", "ht[{}]"], ["out[{}]"], reciprocals=reciprocals)

    def block(lines):
        return "\n".join("    " + line for line in lines)

    src = (f"import math\n\ndef s0(p, hp):\n{block(staged.loads[0] + staged.bodies[0])}\n"
           f"def s1(t, hp, ht):\n{block(staged.loads[1] + staged.bodies[1])}\n"
           f"def s2(x, hp, ht, out):\n{block(staged.loads[2] + staged.bodies[2])}\n")
    namespace: dict = {}
    exec(src, namespace)
    s0, s1, s2 = (numba.njit(error_model="numpy")(namespace[n]) for n in ("s0", "s1", "s2"))
    hp, ht = np.empty(max(1, staged.n_hoisted[0])), np.empty(max(1, staged.n_hoisted[1]))
    results = []
    for x, t, p in points:
        out = np.full(4, np.nan)
        s0(p, hp)
        s1(t, hp, ht)
        s2(x, hp, ht, out)
        results.append(out)
    return staged, np.array(results)


def test_staged_source_reproduces_casadi():
    func = staged_function()
    rng = np.random.default_rng(0)
    points = [(rng.normal(size=3), rng.uniform(0, 6), rng.uniform(0.5, 2, 2)) for _ in range(50)]
    want = np.array([np.asarray(func(x, t, p)).ravel() for x, t, p in points])
    staged, got = run_staged(func, False, points)
    np.testing.assert_array_equal(got, want)  # same operations: bit for bit
    assert staged.n_instructions[2] < func.n_instructions() / 2  # most of the work is hoisted
    staged, got = run_staged(func, True, points)
    # a few roundings of reciprocals, some in sums that cancel
    np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-15 * np.abs(want).max())
    assert sum(" / " in line for line in staged.bodies[2]) == 1  # one reciprocal of 1 + x2^2


def test_staged_source_checks_its_stages():
    with pytest.raises(ncg.ConfigError, match="stages"):
        ncg.staged_source(staged_function(), [[2], [1]], ["x[{}]", "t", "p[{}]"], ["hp[{}]"],
                          ["out[{}]"])


@pytest.fixture(scope="module")
def table1_stepper(table1):
    return kernels.stepper(plant_function(table1, "full"), kernels.SRA3)


def test_ziggurat_normals_are_standard_normal(table1_stepper):
    # 6 x 50000 x 8 = 2.4e6 draws: moments within 4 standard errors, chi-square of 200 bins
    module = table1_stepper.module
    n_lanes, rounds = 50000, 8
    states = kernels.seed_rng_states(np.random.SeedSequence(3).spawn(n_lanes))
    r0, r1 = states[:, 0].copy(), states[:, 1].copy()
    g = np.empty((6, n_lanes))
    raw = np.empty((6, n_lanes), dtype=np.uint64)
    bad = np.empty(n_lanes, dtype=np.uint64)
    draws = []
    for _ in range(rounds):
        module._normals(r0, r1, g, raw, bad)
        draws.append(g.copy())
    x = np.concatenate(draws).ravel()
    n = x.size
    assert abs(x.mean()) < 4 / np.sqrt(n)
    assert abs(x.var() - 1) < 4 * np.sqrt(2 / n)
    assert abs(stats.kurtosis(x)) < 4 * np.sqrt(24 / n)
    tail = np.mean(np.abs(x) > 3.0)  # includes the ziggurat's tail beyond r = 3.65
    expected = 2 * stats.norm.sf(3.0)
    assert abs(tail - expected) < 4 * np.sqrt(expected / n)
    edges = np.linspace(-4, 4, 201)
    counts, _ = np.histogram(x, edges)
    expect = np.diff(stats.norm.cdf(edges)) * n
    assert stats.chi2.sf(np.sum((counts - expect) ** 2 / expect), len(counts) - 1) > 1e-3


def test_one_compiled_stepper_serves_setups_with_other_numbers(table1, table1_stepper):
    other = load_model(MODELS / "paper_table1.yaml", {"gas.pressure": "2 mbar",
                                                      "laser.power": "300 mW"})
    plant = plant_function(other, "full")
    stepper = kernels.stepper(plant, kernels.SRA3)
    assert stepper.module is table1_stepper.module
    np.testing.assert_array_equal(plant.parameters[[0, 6]], [0.3, other.damping_rate_per_s])
    s = np.array([2e-7, -1e-7, 3e-7, 1e-3, -2e-3, 5e-4])
    np.testing.assert_allclose(np.asarray(plant(s, [0.7, 1, 0, 0], [1e-15, 0, 0])).ravel(),
                               np.asarray(other.symbolic.lab_dynamics(s, 0.7, [1e-15, 0, 0])).ravel(),
                               rtol=1e-14)


def test_blocks_do_not_depend_on_the_split(table1, table1_stepper):
    # the same particles advanced as one block or as three uneven ones, bit for bit
    n, steps, h = 11, 200, 1e-9
    rng = np.random.default_rng(5)
    init = np.tile(table1.equilibrium_state, (n, 1))
    init[:, :3] += rng.normal(size=(n, 3)) * 1e-7
    thetas = 2e6 * h * (np.arange(steps)[:, None] + np.array(kernels.SRA3.c0))
    ht = np.empty((steps, 3, table1_stepper._n1))
    module = table1_stepper.module
    drives = kernels.drive_inputs(thetas)
    module.stage1(0, steps, drives, table1_stepper._hp, ht)
    results = []
    for bounds in ([0, n], [0, 3, 4, 11]):
        states = init.copy()
        rng_states = kernels.seed_rng_states(np.random.SeedSequence(1).spawn(n))
        saved = np.full((3, n, 6), np.nan)
        for lo, hi in itertools.pairwise(bounds):
            module.blocks(lo, hi, states, np.ones(n, np.bool_), np.full(n, -1), 0, steps, h,
                          table1_stepper._hp, ht, drives, kernels.NO_TECHNICAL_NOISE,
                          np.zeros((n, 3)), np.full(3, 5e3), rng_states,
                          table1.equilibrium_state[:3].copy(), np.ones(3), 1e-10, 100, saved, 0,
                          kernels.NO_REPLAY)
        results.append((states, rng_states, saved))
    for a, b in zip(*results, strict=True):
        np.testing.assert_array_equal(a, b)
    assert np.all(np.isfinite(results[0][2][1:]))
