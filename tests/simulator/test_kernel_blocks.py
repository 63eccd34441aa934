"""The stepper's blocks of lanes and its per-process source cache (saddlectl.simulator.kernels)."""

import numba
import numpy as np
import pytest
from testkit import MODELS

from saddlectl import load_model
from saddlectl.simulator import kernels
from saddlectl.simulator.plant import plant_function


def advance(model, stepper, n_particles: int, n_steps: int, *, seed: int = 3, spread_m=1e-7,
            diffusion=5e3, escape=(1e-10, None)):
    """(states, rng states, saved) after ``n_steps`` of an ensemble ``spread_m`` wide (1 ns steps).

    ``escape``: (escape_r2, escape_scale) of the stepper (default a sphere of 10 um).
    """
    h = 1e-9
    rng = np.random.default_rng(seed)
    states = np.tile(model.equilibrium_state, (n_particles, 1))
    states[:, :3] += rng.normal(size=(n_particles, 3)) * spread_m
    rng_states = kernels.seed_rng_states(np.random.SeedSequence(seed).spawn(n_particles))
    saved = np.full((n_steps // 50 + 1, n_particles, 6), np.nan)
    thetas = 2e6 * h * (np.arange(n_steps)[:, None] + np.array(kernels.SRA3.c0))
    stepper(states, np.ones(n_particles, np.bool_), np.full(n_particles, -1, np.int64), 0,
            n_steps, h, kernels.drive_inputs(thetas), np.zeros((n_particles, 3)),
            np.full(3, diffusion), rng_states, model.equilibrium_state[:3].copy(), escape[0], 50,
            saved, 0, escape_scale=escape[1])
    return states, rng_states, saved


@pytest.mark.parametrize("plant", ["full", "linear"])
def test_trajectories_do_not_depend_on_the_block_lanes_or_threads(table1, plant, monkeypatch):
    # 23 particles as one block of 23 lanes, as blocks of 5 (4 of 5 and one of 3), on 1 and 2
    # threads: the same numbers bit for bit (lanes are independent, no fast-math)
    stepper = kernels.stepper(plant_function(table1, plant), kernels.SRA3)
    threads = numba.get_num_threads()
    results = []
    try:
        for lanes, n_threads in ((1000, 1), (5, 1), (5, 2)):
            monkeypatch.setattr(kernels, "BLOCK_LANES", lanes)
            numba.set_num_threads(min(n_threads, numba.config.NUMBA_NUM_THREADS))
            results.append(advance(table1, stepper, 23, 300))
    finally:
        numba.set_num_threads(threads)
    for other in results[1:]:
        for a, b in zip(results[0], other, strict=True):
            np.testing.assert_array_equal(a, b)
    assert np.all(np.isfinite(results[0][2][1:]))  # (row 0, the initial state, is the caller's)


@pytest.mark.parametrize("plant", ["full", "vectorial surrogate"])
def test_trajectories_do_not_depend_on_the_time_tiles(table1, plant, monkeypatch):
    # the shared inputs' part computed per tile of 300 (all), 1 or 7 steps, on 1 and 2 threads,
    # in blocks of 7 lanes: the same numbers bit for bit (the surrogate's ensemble at its thermal
    # diffusion, partly lost from its region: escapes across tiles too)
    kwargs = {}
    if plant == "full":
        model, func = table1, plant_function(table1, "full")
    else:
        model = load_model(MODELS / "paper_table1.yaml", {
            "beam.focusing.model": "vectorial", "beam.focusing.filling_factor": 1.0,
            "beam.focusing.aperture": False, "forces.scattering": False})
        func = plant_function(model, "full")
        kwargs = dict(spread_m=0.5 * func.surrogate.semi_axes_m.min(), diffusion=3.0,
                      escape=(1.0, 1.0 / func.surrogate.semi_axes_m))
    stepper = kernels.stepper(func, kernels.SRA3)
    per_step = 8 * len(kernels.SRA3.c0) * stepper._n1
    threads = numba.get_num_threads()
    results = []
    monkeypatch.setattr(kernels, "BLOCK_LANES", 7)
    try:
        for steps, n_threads in ((300, 1), (1, 1), (7, 2)):
            monkeypatch.setattr(kernels, "TILE_BYTES", steps * per_step)
            assert kernels.tile_steps(stepper._n1, len(kernels.SRA3.c0)) == steps
            numba.set_num_threads(min(n_threads, numba.config.NUMBA_NUM_THREADS))
            results.append(advance(model, stepper, 23, 300, **kwargs))
    finally:
        numba.set_num_threads(threads)
    kept = np.isfinite(results[0][2][-1, :, 0])
    for states, rng_states, saved in results[1:]:
        # (an escaped particle's last state and generator are not used again)
        np.testing.assert_array_equal(saved, results[0][2])
        np.testing.assert_array_equal(states[kept], results[0][0][kept])
        np.testing.assert_array_equal(rng_states[kept], results[0][1][kept])
    assert kept.any()
    assert kept.all() if plant == "full" else not kept.all()


def test_spawned_rng_states_are_those_of_numpys_seed_sequence():
    # the compiled SeedSequence hash against numpy's, for one- to three-word seeds
    for seed in (0, 1, 2**32 - 1, 2**32 + 7, 2**70 + 3, 987654321):
        for n in (1, 5, 300):
            np.testing.assert_array_equal(
                kernels.spawned_rng_states(seed, n),
                kernels.seed_rng_states(np.random.SeedSequence(seed).spawn(n)))


def test_a_plant_structure_is_translated_once_per_process(table1, monkeypatch):
    monkeypatch.setattr(kernels, "_SOURCES", {})  # a fresh cache: other tests of the worker fill it
    plant = plant_function(table1, "full")
    first = kernels.stepper(plant, kernels.SRA3)

    def refuse(*args, **kwargs):
        raise AssertionError("stepper_source called again for a cached plant structure")

    monkeypatch.setattr(kernels, "stepper_source", refuse)
    again = kernels.stepper(plant_function(table1, "full"), kernels.SRA3)  # a new PlantFunction
    assert again.module is first.module
    np.testing.assert_array_equal(again.parameters, first.parameters)
    # another tableau or variant is another text: translated (here: refused)
    with pytest.raises(AssertionError, match="stepper_source called again"):
        kernels.stepper(plant, kernels.SRA1)
    with pytest.raises(AssertionError, match="stepper_source called again"):
        kernels.stepper(plant, kernels.SRA3, per_particle=True)


def test_a_plain_casadi_plant_is_translated_every_time(table1, monkeypatch):
    # a plant without a cached parametric form has no identity to key on
    plain = table1.symbolic.lab_dynamics
    kernels.stepper(plain, kernels.SRA3)
    calls = []
    original = kernels.stepper_source

    def counted(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(kernels, "stepper_source", counted)
    kernels.stepper(plain, kernels.SRA3)
    assert calls == [1]
