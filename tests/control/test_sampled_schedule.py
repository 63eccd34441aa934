"""The exact covariance of a sampled LQG schedule against the continuous closed loop and itself."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from testkit import MODELS

from saddlectl.control.lqg import closed_loop_transient, design_lti_lqg
from saddlectl.control.sampled_schedule import sampled_closed_loop_transient
from saddlectl.errors import ConfigError
from saddlectl.model import load_model


@pytest.fixture(scope="module")
def schedule():
    model = load_model(MODELS / "quantum_uhv.yaml")
    w0 = 1.5 * model.omega_c_closed_form()
    nominal = design_lti_lqg(model, w0, input_weight=0.1)
    fast = design_lti_lqg(model, w0, input_weight=0.1, filter_noise_factor=100.0)
    p0 = 1e4 * nominal.closed_loop_covariance()[:6, :6]
    return model, [(0.0, fast), (3e-6, nominal)], p0


def _error(model, stages, p0, fs):
    times = [2e-6, 4e-6, 6e-6]
    sampled = sampled_closed_loop_transient(stages, p0, times, model=model, sample_rate_hz=fs)
    continuous = closed_loop_transient(stages, p0, times)
    diag = np.arange(3)
    return np.max(np.abs(sampled[:, diag, diag] / continuous[:, diag, diag] - 1))


def test_sampled_schedule_tends_to_the_continuous_closed_loop_at_first_order(schedule):
    """The sampled loop holds the force and acts on the previous sample's estimate: its deviation
    from the continuous prediction is first order in h (halving h halves it, within 15 %), and
    small (< 2 %) at 320 MHz, where |lambda| h is 0.03."""
    model, stages, p0 = schedule
    errors = [_error(model, stages, p0, fs) for fs in (80e6, 160e6, 320e6)]
    assert errors[0] / errors[1] == pytest.approx(2.0, rel=0.15)
    assert errors[1] / errors[2] == pytest.approx(2.0, rel=0.15)
    assert errors[2] < 0.02
    assert _error(model, stages, p0, 10e6) > 0.3  # and far from it at 10 MHz (|lambda| h = 0.82)


def test_sampled_schedule_without_feedback_is_the_free_plant(schedule):
    """With K = 0 the state covariance is the plant's alone, which sampling does not change: it
    equals the continuous propagation up to the noise-driven part (the continuous design's W is
    the rotation average of the lab noise, the sampled plant turns the anisotropic recoil with the
    frame), which is 1e-4 of the covariance here; an error in the plant, the frames or the
    initial state would be of the covariance's own size."""
    model, stages, p0 = schedule
    free = dataclasses.replace(stages[1][1], K=np.zeros_like(stages[1][1].K))
    times = [1e-6, 3e-6]
    sampled = sampled_closed_loop_transient([(0.0, free)], p0, times, model=model, sample_rate_hz=10e6)
    continuous = closed_loop_transient([(0.0, free)], p0, times)
    noise_part = closed_loop_transient([(0.0, free)], 0.0 * p0, times)
    diag = np.arange(6)
    var = continuous[:, diag, diag]
    scale = np.sqrt(var[:, :, None] * var[:, None, :])
    noise = noise_part[:, diag, diag]
    noise_scale = np.sqrt(noise[:, :, None] * noise[:, None, :])
    np.testing.assert_array_less(np.abs(sampled[:, :6, :6] - continuous[:, :6, :6]),
                                 noise_scale + 1e-9 * scale)
    assert np.max(noise / var) < 1e-3


def test_sampled_schedule_refuses_times_between_samples(schedule):
    model, stages, p0 = schedule
    with pytest.raises(ConfigError, match="times_s: expected sorted sample instants"):
        sampled_closed_loop_transient(stages, p0, [1.05e-7], model=model, sample_rate_hz=10e6)
    other = design_lti_lqg(model, 1.2 * stages[0][1].omega_rad_s, input_weight=0.1)
    with pytest.raises(ConfigError, match="the designs differ in the plant"):
        sampled_closed_loop_transient([stages[0], (3e-6, other)], p0, [1e-6], model=model,
                                      sample_rate_hz=10e6)
    with pytest.raises(ConfigError, match="covariance0"):
        sampled_closed_loop_transient(stages, np.eye(5), [1e-6], model=model, sample_rate_hz=10e6)
