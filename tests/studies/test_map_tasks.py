"""The plant check task of ``noise_tolerance`` (saddlectl.verification.noise_check.stationary_variances)."""

from __future__ import annotations

import dataclasses
import pickle
from pathlib import Path

import numpy as np
import pytest

from saddlectl.model import load_model
from saddlectl.physics.technical_noise import Spectrum
from saddlectl.stability import noise_response as nr
from saddlectl.verification.noise_check import StationaryNoiseRun, stationary_variances

MODELS = Path(__file__).resolve().parents[2] / "models"


@pytest.fixture(scope="module")
def run():
    model = load_model(MODELS / "paper_table1.yaml")
    omega = 1.5 * model.omega_c_closed_form()
    level = 1e-8  # raises the transverse variance by 70 % over the thermal one
    response = nr.white_response(model, omega, nr.NoiseLevels.only("relative_intensity", level))
    rng = np.random.default_rng(4)
    initial = model.equilibrium_state + rng.multivariate_normal(np.zeros(6), response.covariance_lab_t0,
                                                                size=200, method="eigh")
    spectra = {"relative_intensity": Spectrum(unit="1/Hz", level=level)}
    task = StationaryNoiseRun(model, omega, 6e-5, 1e-8, 1e-5, 50, 200, 9, "full", initial, spectra)
    return task, response


def test_stationary_variances_against_the_prediction(run):
    """Started stationary, 200 particles keep the predicted variances: per axis within 4 sigma of the
    ensemble estimate plus 5 % (the time samples of one particle are correlated, so the spread of
    the time averages is the honest sigma; 5 % for the finite averaging window). Without the noise
    the transverse variance is 40 % lower: 7 sigma away."""
    task, response = run
    out = stationary_variances(task)
    assert out["survival_fraction"] == 1.0
    predicted = response.position_variance_m2
    assert np.all(np.abs(out["variance_m2"] - predicted) < 4 * out["sigma_m2"] + 0.05 * predicted)


def test_pickled_payload_gives_the_same_numbers(run):
    task, _ = run
    task = dataclasses.replace(task, n_particles=20, initial=task.initial[:20])
    a, b = stationary_variances(task), stationary_variances(pickle.loads(pickle.dumps(task)))
    np.testing.assert_array_equal(a["variance_m2"], b["variance_m2"])
    np.testing.assert_array_equal(a["sigma_m2"], b["sigma_m2"])


def test_one_particle_has_no_estimate(run):
    task, _ = run
    task = dataclasses.replace(task, n_particles=1, initial=task.initial[:1])
    out = stationary_variances(task)
    assert np.isnan(out["variance_m2"]).all() and np.isnan(out["sigma_m2"]).all()
