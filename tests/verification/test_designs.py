"""Checks of sampled LQG designs on the plant (saddlectl.verification.designs)."""

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from saddlectl import load_model
from saddlectl.control.delay import StateSpaceController, delay_design
from saddlectl.control.fixed_point_controller import FixedPointController, fixed_point_lqg
from saddlectl.control.occupation_designs import occupation_design
from saddlectl.control.sampled_controller import PeriodicLqgController
from saddlectl.errors import ConfigError
from saddlectl.quantum.normal_modes import normal_modes
from saddlectl.verification.designs import (
    OccupationCheck,
    OccupationChecks,
    OccupationPoint,
    check_design_occupations,
    check_occupation_point,
    loop_controller,
    run_design,
)

MODELS = Path(__file__).resolve().parents[2] / "models"


@pytest.fixture(scope="module")
def uhv_design():
    model = load_model(MODELS / "paper_feedback.yaml", overrides={"gas.pressure": "1e-9 mbar"})
    omega = 1.5 * model.omega_c_closed_form()
    modes = normal_modes(model, omega)
    return model, modes, occupation_design(model, modes, omega, 12 * omega / math.pi,
                                           "periodic/occupation/0.001")


def test_simulated_occupations_agree_with_the_design_within_4_sigma(uhv_design):
    """Fixed seed; sigma is the particle-to-particle spread / sqrt(64) of each mode's
    time-averaged occupation."""
    model, modes, design = uhv_design
    check = check_design_occupations(model, design, n_particles=64, duration_s=40e-6,
                                     warmup_s=5e-6, substeps=10, seed=3, modes=modes)
    assert check.survived == 1.0
    fs = design.plant.sample_rate_hz
    # round(duration fs) saved states, the last one (after the last sample) dropped, and the warm-up
    assert check.n_samples == round(40e-6 * fs) - 1 - round(5e-6 * fs)
    assert np.all(check.sigma > 0)
    assert np.all(np.abs(check.simulated - check.predicted) < 4 * check.sigma)
    record = check.as_record()
    assert set(record) == {"predicted", "simulated", "sigma", "survived", "n_samples"}


def test_run_design_refuses_a_step_that_does_not_divide_the_sample_period(uhv_design):
    model, _, design = uhv_design
    dt = 1.0 / (2.5 * design.plant.sample_rate_hz)
    with pytest.raises(ConfigError, match=r"dt_s: 1/\(fs dt_s\) = 2\.5 must be an integer"):
        run_design(model, design, n_particles=2, duration_s=1e-6, dt_s=dt, seed=0)


def test_each_design_type_runs_in_its_controller(uhv_design):
    """The controller follows the design's type (no attribute sniffing)."""
    model, _, design = uhv_design
    assert isinstance(loop_controller(design, 3), PeriodicLqgController)
    delayed = delay_design(design, delay_samples=2)
    assert isinstance(loop_controller(delayed, 3), StateSpaceController)
    assert isinstance(loop_controller(fixed_point_lqg(delayed), 3), FixedPointController)
    # an object that has the attributes but is not a design is refused, by its type
    mimic = SimpleNamespace(plant=design.plant, delay_samples=0,
                            make_controller=lambda *a, **k: None,
                            stationary_initial_states=design.stationary_initial_states)
    with pytest.raises(ConfigError, match="design: got a SimpleNamespace, expected a SampledLqgDesign"):
        loop_controller(mimic, 3)
    with pytest.raises(ConfigError, match="design: got a SimpleNamespace"):
        run_design(model, mimic, n_particles=2, duration_s=1e-6,
                   dt_s=1.0 / design.plant.sample_rate_hz, seed=0)


def test_occupation_checks_gather_points_with_their_status():
    ok = OccupationCheck(predicted=np.array([1.0, 2.0, 4.0]), simulated=np.array([1.5, 2.0, 3.0]),
                         sigma=np.array([0.25, 0.5, 0.5]), survived=0.75, n_samples=10)
    table = OccupationChecks.from_records([ok.as_record(), None, "failed: task Boom", ok])
    assert table.status == ("ok", "no design", "failed: task Boom", "ok")
    np.testing.assert_array_equal(table.deviation_sigma[0], [2.0, 0.0, -2.0])
    np.testing.assert_array_equal(table.deviation_sigma[3], table.deviation_sigma[0])
    assert np.all(np.isnan(table.predicted[1:3])) and np.all(np.isnan(table.deviation_sigma[1:3]))
    np.testing.assert_array_equal(table.survived, [0.75, np.nan, np.nan, 0.75])


def test_occupation_point_is_the_check_of_the_named_design_at_the_grid_point(uhv_design):
    """The grid point's setup, design and seed give the same check as building them by hand."""
    model, modes, design = uhv_design
    omega, fs = design.plant.omega_rad_s, design.plant.sample_rate_hz
    point = OccupationPoint(json.dumps(model.setup.model_dump(mode="json")), omega, fs,
                            model.setup.gas.pressure,
                            tuple(model.setup.detection.efficiency.as_tuple()),
                            "periodic/occupation/0.001", 5, n_particles=4, duration_s=4e-6,
                            warmup_s=1e-6, substeps=2)
    found = check_occupation_point(point)
    direct = check_design_occupations(model, design, n_particles=4, duration_s=4e-6, warmup_s=1e-6,
                                      substeps=2, seed=5, modes=modes)
    assert found.as_record() == direct.as_record()


def test_grid_checks_snap_the_points_and_check_the_lowest_total_design():
    """Each asked point goes to the nearest grid point in log with the design of lowest total
    occupation there; a point where no design has all three modes gets no task, and its variables
    say "no design"; the seeds are the spawned children of the sequence, one per asked point."""
    import xarray as xr

    from saddlectl.control.occupation_designs import OccupationGrid
    from saddlectl.verification.designs import plan_grid_checks

    col = {"occupation": [[[0.2, 3.0, 0.9], [0.4, 0.1, 0.8]], [[np.nan, 1.0, 1.0]] * 2],
           "floor": [[0.1] * 3] * 2, "weak_floor": [[0.1] * 3] * 2, "weak_parameter": [[0.01] * 3] * 2,
           "gas_heating": [1.0, 2.0, 3.0], "status": ["ok"] * 2}
    grid = OccupationGrid.from_columns([col], pressures_Pa=[1e-7], efficiencies=[0.1, 1.0],
                                       names=("a", "b"))
    effs = [(0.1, 0.1, 0.1), (1.0, 1.0, 1.0)]
    plan = plan_grid_checks(grid, [(3e-7, 0.12), (1e-7, 0.9)], setup_json="{}", omega_rad_s=1e6,
                            sample_rate_hz=4e6, axis_efficiencies=effs,
                            seed_sequence=np.random.SeedSequence(7), n_particles=8, duration_s=1e-5,
                            warmup_s=1e-6, substeps=2, plant="linear")
    assert plan.keys == ("mc/0", "mc/1") and plan.designs == ("b", "")  # total 1.3 < 4.1
    assert plan.pressures_Pa == (1e-7, 1e-7) and plan.efficiencies == (0.1, 1.0)
    (task,) = plan.tasks.values()
    seed = int(np.random.SeedSequence(7).spawn(2)[0].generate_state(1)[0])
    assert list(plan.tasks) == ["mc/0"] and (task.design, task.efficiencies, task.seed) == (
        "b", effs[0], seed)
    assert (task.n_particles, task.duration_s, task.substeps, task.plant) == (8, 1e-5, 2, "linear")
    check = OccupationCheck(predicted=np.array([1.0, 2.0, 3.0]), simulated=np.array([1.1, 2.0, 2.7]),
                            sigma=np.array([0.1, 0.5, 0.1]), survived=1.0, n_samples=10)
    ds = xr.Dataset(plan.variables(OccupationChecks.from_records([check, None])))
    np.testing.assert_allclose(ds["mc_deviation_sigma"].values[0], [1.0, 0.0, -3.0], rtol=1e-12)
    assert ds["mc_status"].values.tolist() == ["ok", "no design"]
    assert ds["mc_simulated_occupation"].attrs["long_name"] == "8 particles, 1e-05 s, linear plant"
    assert np.all(np.isnan(ds["mc_simulated_occupation"].values[1]))
