"""The parameter model of the LQG loop studies (saddlectl.studies.lqg_params)."""

import math
from pathlib import Path

import pytest
import yaml

from saddlectl import load_model
from saddlectl.config.loading import validate
from saddlectl.errors import ConfigError
from saddlectl.studies.kinds.lqg import LqgParams
from saddlectl.studies.kinds.lqg_delay import LqgDelayParams
from saddlectl.studies.lqg_params import LqgLoopParams, check_loop

MODELS = Path(__file__).resolve().parents[2] / "models"
SHARED = ("omega_ratio", "sample_rate_hz", "duration_s", "n_particles", "plant")


def test_both_kinds_share_the_loop_and_state_what_differs():
    for kind in (LqgParams, LqgDelayParams):
        assert issubclass(kind, LqgLoopParams)
        assert tuple(kind.model_fields)[:len(SHARED)] == SHARED
    # the defaults each kind keeps: Fig. 9's ensemble, and the smaller one of the latency scan
    assert (LqgParams().duration_s, LqgParams().n_particles) == (0.5e-3, 200)
    assert (LqgDelayParams().duration_s, LqgDelayParams().n_particles) == (0.3e-3, 50)
    with pytest.raises(ConfigError, match=r"params\.n_particles"):
        validate(LqgDelayParams, {"n_particles": 1}, prefix="params.")
    validate(LqgParams, {"n_particles": 1}, prefix="params.")  # one particle is a trace
    with pytest.raises(ConfigError, match=r"params\.extra"):
        validate(LqgDelayParams, {"extra": 1}, prefix="params.")
    model = load_model(MODELS / "paper_feedback.yaml")
    assert LqgDelayParams(omega_ratio=2.0).omega_rad_s(model) == 2.0 * model.omega_c_closed_form()


def test_check_loop_names_the_rate_and_the_latency():
    setup = yaml.safe_load((MODELS / "paper_feedback.yaml").read_text())
    omega = 1.5 * load_model(MODELS / "paper_feedback.yaml").omega_c_closed_form()
    half_turn = round(math.pi * 50e6 / omega)
    check_loop(LqgLoopParams(), setup, longest_delay_samples=half_turn)
    with pytest.raises(ConfigError, match=rf"params\.delay_samples: got {half_turn + 1}, expected "
                                          rf"at most {half_turn} samples"):
        check_loop(LqgLoopParams(), setup, longest_delay_samples=half_turn + 1)
    with pytest.raises(ConfigError, match=r"params\.sample_rate_hz: got 1e\+06 Hz, expected at "
                                          "least two samples per half-turn"):
        check_loop(LqgLoopParams(sample_rate_hz=1e6), setup, longest_delay_samples=0)
