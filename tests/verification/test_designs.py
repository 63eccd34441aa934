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
