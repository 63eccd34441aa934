"""The slow stop held by feedback (saddlectl.protocols.slow_stop)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from saddlectl.linear.gaussian import LinearGaussianModel
from saddlectl.model import load_model
from saddlectl.protocols.optimal import orientation_targets
from saddlectl.protocols.slow_stop import slow_stop

MODELS = Path(__file__).resolve().parents[2] / "models"


@pytest.fixture(scope="module")
def lgm():
    return LinearGaussianModel(load_model(MODELS / "paper_feedback.yaml"))


@pytest.mark.parametrize("wanted_s", [3e-6, 8e-6])
def test_ramp_is_snapped_to_the_orientation(lgm, wanted_s):
    """theta(tau) is an orientation target, the nearest one: tau is within pi / omega0 of the wish
    (targets are pi apart in theta, and a linear ramp turns by omega0 tau / 2)."""
    w0 = 1.5 * lgm.model.omega_c_closed_form()
    stop = slow_stop(lgm, omega0_rad_s=w0, ramp_duration_s=wanted_s, expansion_s=2e-6, direction_rad=0.0,
                     theta0_rad=0.0, omega_max_rad_s=2 * w0, slew_limit_rad_s2=1e12, force_limit_N=2e-15)
    tau = stop.ramp_duration_s
    assert abs(tau - wanted_s) <= math.pi / w0 * (1 + 1e-9)
    theta = float(stop.with_feedback.theta(tau))
    targets = orientation_targets(lgm, 0.0, 0.0, theta + 4.0)
    assert np.min(np.abs(targets - theta)) < 1e-9
    assert stop.duration_s == pytest.approx(tau + 1e-6 + 2e-6, rel=1e-15)
    assert stop.with_feedback.feedback_windows_s == ((0.0, tau + 1e-6),)
    assert stop.with_feedback.force_limit_N == 2e-15 and stop.without_feedback.force_limit_N is None
    np.testing.assert_array_equal(stop.with_feedback.omega_rad_s, stop.without_feedback.omega_rad_s)
    assert stop.with_feedback.omega(np.array([tau]))[0] == pytest.approx(0.0, abs=1e-6 * w0)
