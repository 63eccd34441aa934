"""Checks of sampled LQG designs on the plant (saddlectl.verification.designs)."""

import math
from pathlib import Path

import numpy as np
import pytest

from saddlectl import load_model
from saddlectl.control.occupation_designs import occupation_design
from saddlectl.errors import ConfigError
from saddlectl.quantum.normal_modes import normal_modes
from saddlectl.verification.designs import check_design_occupations, run_design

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
