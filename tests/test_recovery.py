"""The recovery protocol after a state expansion (study kind ``recovery``)."""

from __future__ import annotations

import numpy as np
import pytest

from saddlectl.model import load_model
from saddlectl.protocols.gaussian import (
    ExpansionObjective,
    LinearGaussianModel,
    peak_separation_m,
    transverse_escape_probability,
)
from saddlectl.protocols.optimal import ProblemSetup, optimal_switching
from saddlectl.studies.kinds.recovery import predicted_recapture, recovery_protocol
from tests.conftest import MODELS

SLEW = 1e12


@pytest.fixture(scope="module")
def problem():
    model = load_model(MODELS / "paper_feedback.yaml")
    lgm = LinearGaussianModel(model)
    w0 = 1.5 * model.omega_c_closed_form()
    setup = ProblemSetup(w0, 12e-6, 2 * model.omega_c_closed_form(), SLEW, lgm.initial_covariance(w0),
                         ExpansionObjective())
    return lgm, setup, optimal_switching(lgm, setup, [w0, 0.0], grid_points=8).protocol


def test_spin_up_at_the_slew_limit_from_the_end_of_the_expansion(problem):
    _, setup, expansion = problem
    w0, peak = setup.omega0_rad_s, 1.2 * setup.omega0_rad_s
    pr, settle = recovery_protocol(expansion, peak_rad_s=peak, omega0_rad_s=w0, cooling_s=5e-6,
                                   label="test")
    t_end = expansion.duration_s
    assert settle == pytest.approx(t_end + peak / SLEW + (peak - w0) / SLEW, rel=1e-12)
    np.testing.assert_allclose(pr.omega(np.array([t_end, t_end + peak / SLEW, settle, settle + 5e-6])),
                               [0.0, peak, w0, w0], rtol=1e-12, atol=1e-6)
    np.testing.assert_array_equal(pr.omega(expansion.times_s), expansion.omega_rad_s)
    assert pr.max_abs_domega_dt == pytest.approx(SLEW, rel=1e-9)
    assert pr.duration_s == pytest.approx(settle + 5e-6, rel=1e-12)


def test_predicted_recapture_counts_the_whole_spin_up(problem):
    """The largest escape probability over [T, settle] includes the one at T (the expansion's
    bound, <= 1 %) and grows while Omega is below Omega_c."""
    lgm, setup, expansion = problem
    w0 = setup.omega0_rad_s
    pr, settle = recovery_protocol(expansion, peak_rad_s=w0, omega0_rad_s=w0, cooling_s=5e-6,
                                   label="naive")
    radius = 0.1 * peak_separation_m(lgm.model)
    t_end = expansion.duration_s
    c = lgm.propagate(pr, [0.0, t_end], setup.covariance0)[1][-1]
    at_t = float(transverse_escape_probability(c[0, 0], c[0, 1], c[1, 1], radius))
    p = predicted_recapture(lgm, pr, setup.covariance0, start_s=t_end, settle_s=settle, radius_m=radius,
                            n=30)
    assert 0.0 <= p <= 1.0 - at_t + 1e-12
    assert at_t <= 0.0101
