"""Planning the force tone of the force-sensitivity check (saddlectl.verification.force_tone)."""

from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from saddlectl import load_model
from saddlectl.errors import ConfigError
from saddlectl.quantum.force_sensitivity import force_sensitivity
from saddlectl.verification.force_tone import (
    ToneCheckSettings,
    check_frequency_hz,
    plan_tone,
    sample_period,
)

MODELS = Path(__file__).resolve().parents[2] / "models"


def test_sample_period_is_a_whole_number_of_steps():
    h, steps = sample_period(50e6, 10e-9)
    assert steps == 2 and h == pytest.approx(20e-9, rel=1e-15)
    assert sample_period(200e6, 10e-9) == (10e-9, 1)  # never below one step


def test_plan_gives_the_requested_snr_and_the_free_response():
    model = load_model(MODELS / "paper_feedback.yaml", overrides={"gas.pressure": "1e-9 mbar"})
    omega = 1.5 * model.omega_c_closed_form()
    plan = plan_tone(model, omega, None, frequency_hz=1.2e5, axis=0, snr=100.0,
                     sample_dt_s=20e-9, n_samples=5000)
    assert abs(plan.expected_m) ** 2 / plan.noise_variance_m2 == pytest.approx(100.0, rel=1e-12)
    h0 = force_sensitivity(model, omega, [1.2e5]).response_m_per_N[0, 0]
    assert plan.response_m_per_N == pytest.approx(complex(h0), rel=1e-14)
    assert plan.expected_m == pytest.approx(complex(h0) * plan.force_N, rel=1e-14)
    # away from the lines S_y is flat over the window: the exact noise is the flat formula's
    assert plan.snr_flat == pytest.approx(100.0, rel=1e-2)
    assert np.isfinite(plan.force_asd_N_per_sqrt_hz) and plan.force_asd_N_per_sqrt_hz > 0


def test_check_frequency_is_the_minimum_with_feedback_and_below_it_free():
    minimum = SimpleNamespace(frequency_hz=np.array([1.5e5, 2.5e5, 0.7e5]))
    assert check_frequency_hz(minimum, axis=1, case="feedback", free_detuning_hz=1e4) == 2.5e5
    assert check_frequency_hz(minimum, axis=2, case="free", free_detuning_hz=1e4) == 0.6e5


def test_sampling_the_check_cannot_use_is_refused():
    ok = ToneCheckSettings("x", 4, 2, 1e-3, 1e-4, 50e6, 1e-8)
    ok.check_sampling(free_detuning_hz=10e3)
    ok.check_sampling(free_detuning_hz=None)  # no free check: no band to leave
    with pytest.raises(ConfigError, match=r"^params\.dt_s: got 1e-07 s, longer than one sample"):
        replace(ok, dt_s=1e-7).check_sampling(prefix="params.")
    with pytest.raises(ConfigError, match=r"^segment_s: got 1e-06 s, fewer than 64 samples at "
                                          r"sample_rate_hz = 5e\+07 Hz"):
        replace(ok, segment_s=1e-6).check_sampling()
    # the lock-in's band is WINDOW_SPAN_BINS / segment_s = 4 kHz for a 1 ms segment
    with pytest.raises(ConfigError, match=r"free_detuning_hz: got 4000 Hz, within the lock-in's "
                                          "band 4000 Hz"):
        ok.check_sampling(free_detuning_hz=4e3)
    ok.check_sampling(free_detuning_hz=4.001e3)
