"""Feedback on the vectorial focus: the sampled plant of a shape-changing focus and its periodic LQG.

A linearly polarised vectorial focus changes shape as it turns, so the exact rotating-frame
discretisation does not apply; its sampled plant composes exact exponentials of the periodic lab
Jacobian (saddlectl.linear.sampled). Checked against the exact route where both apply
(circular polarisation), for convergence in the number of pieces, and by simulating the periodic
LQG designed on it on the nonlinear plant with the vectorial field (its force surrogate).
"""

import math

import numpy as np
import pytest
from testkit import MODELS

from saddlectl import load_model
from saddlectl.control import design_periodic_lqg, design_sampled_lti_lqg
from saddlectl.errors import ConfigError
from saddlectl.linear import sampled as disc
from saddlectl.linear.sampled import commensurate_sample_rates
from saddlectl.verification.designs import simulate_designs

UNCLIPPED = {"beam.focusing.model": "vectorial", "forces.scattering": False,
             "beam.focusing.filling_factor": 1.0, "beam.focusing.aperture": False}


def _model(polarization):
    return load_model(MODELS / "paper_feedback.yaml", {**UNCLIPPED, "laser.polarization": polarization})


def _pieces_plant(model, omega, fs, n):
    eq = model.equilibrium_state
    b_lab = np.asarray(model.symbolic.lab_jacobians(eq, 0.0)[1])
    s_force = model.force_psd_two_sided.copy()
    return disc._shape_changing_plant(model, omega, fs, 0, n, 0.0, b_lab, s_force,
                                      model.imprecision_psd_two_sided, n)


def _relative(a, b):
    return float(np.max(np.linalg.norm(a - b, axis=(1, 2)) / np.linalg.norm(b, axis=(1, 2))))


def test_pieces_route_equals_the_exact_route_for_a_rigid_focus():
    model = _model("circular")
    omega = 1.5 * model.omega_c_closed_form()
    fs = commensurate_sample_rates(omega, 10e6)[0]
    exact = disc.discretize_lab_plant(model, omega, fs)
    pieces = _pieces_plant(model, omega, fs, exact.n_samples)
    for name in ("A_d", "B_d", "W_d"):
        assert _relative(getattr(pieces, name), getattr(exact, name)) < 1e-6, name


def test_pieces_route_has_converged_for_linear_polarisation(monkeypatch):
    model = _model("x")
    omega = 1.5 * model.omega_c_closed_form()
    fs = commensurate_sample_rates(omega, 10e6)[0]
    plant = disc.discretize_lab_plant(model, omega, fs)
    assert plant.rotating is None and plant.periodic_samples == plant.n_samples
    monkeypatch.setattr(disc, "SHAPE_CHANGING_SUBSTEPS", 4 * disc.SHAPE_CHANGING_SUBSTEPS)
    finer = disc.discretize_lab_plant(model, omega, fs)
    for name in ("A_d", "B_d", "W_d"):
        assert _relative(getattr(plant, name), getattr(finer, name)) < 1e-6, name  # measured 2.1e-7
    # periodic: a span past the stored period repeats it
    later = plant.span(plant.n_samples, 3)
    np.testing.assert_array_equal(later.A_d, plant.A_d[:3])
    np.testing.assert_allclose(later.thetas_rad, plant.thetas_rad[:3] + math.pi, rtol=1e-12)


def test_periodic_lqg_of_linear_polarisation_holds_on_the_nonlinear_plant():
    """Periodic LQG (16 gain pairs per half-turn) for the x-polarised unclipped paper beam at
    1e-5 mbar, 1.5 Omega_c: 100 particles on the full plant (vectorial force surrogate) over 0.3 ms
    after a 0.3 ms warm-up reproduce the predicted rotating-frame energies per axis at 4 sigma
    (sigma from the spread of per-particle time averages, about 2 %)."""
    model = _model("x")
    omega = 1.5 * model.omega_c_closed_form()
    fs = commensurate_sample_rates(omega, 10e6)[0]
    design = design_periodic_lqg(model, omega, fs)
    assert np.all(np.abs(design.closed_loop_multipliers) < 1)
    result = simulate_designs(model, {"periodic": design}, n_particles=100, duration_s=6e-4,
                              dt_s=1 / (10 * fs), seed=3, warmup_s=3e-4)["periodic"]
    assert result.survived == 1.0
    sim, sigma, pred = (result.simulated_energy_J, result.simulated_energy_sigma_J,
                        result.predicted_energy_J)
    assert np.all(sigma / pred < 0.03)
    assert np.all(np.abs(sim - pred) < 4 * sigma), (sim / pred, sigma / pred)
    assert np.all(np.isnan(result.predicted_mode_occupations))  # no constant normal modes


def test_lti_design_refuses_a_shape_changing_focus():
    model = _model("x")
    omega = 1.5 * model.omega_c_closed_form()
    fs = commensurate_sample_rates(omega, 10e6)[0]
    with pytest.raises(ConfigError, match="an LTI rotating-frame design needs a focus that rotates rigidly"):
        design_sampled_lti_lqg(model, omega, fs)
