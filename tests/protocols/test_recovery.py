"""Recovery after an expansion: spin-up prediction, candidate search (saddlectl.protocols.recovery)."""

from __future__ import annotations

import math
import pickle
from pathlib import Path

import numpy as np
import pytest

from saddlectl.control.lqg import design_lti_lqg
from saddlectl.frames import frame_transform
from saddlectl.linear.gaussian import LinearGaussianModel
from saddlectl.model import load_model
from saddlectl.protocols.gaussian import ExpansionObjective, initial_covariance, peak_separation_m
from saddlectl.protocols.optimal import ProblemSetup, optimal_switching
from saddlectl.protocols.recovery import (
    RecoveryCandidate,
    candidate_specs,
    choose_candidate,
    cooling_prediction,
    first_crossing,
    predict_candidate,
    predicted_recapture,
    recovery_search,
    search_candidates,
    spin_up,
    stages_of,
)
from saddlectl.quantum.gaussian_states import GaussianState
from saddlectl.quantum.normal_modes import normal_modes

MODELS = Path(__file__).resolve().parents[2] / "models"
SLEW = 1e12


def _candidate(recapture: float, cycle: float, ratio: float = 1.5) -> RecoveryCandidate:
    return RecoveryCandidate(ratio, 0.1, 1.0, 1e-5, 1e-6, recapture, 0.5 * recapture, cycle - 1e-6, cycle)


def test_choose_candidate_takes_the_shortest_cycle_within_the_tolerance():
    cands = [_candidate(0.990, 30e-6, 1.0), _candidate(0.9995, 50e-6, 2.0), _candidate(0.9993, 20e-6, 3.0),
             _candidate(0.9999, math.nan, 4.0)]
    assert choose_candidate(cands, 1e-3).peak_omega_ratio == 3.0  # 0.990 is out, 0.9993 is fastest
    assert choose_candidate(cands, 1e-5).peak_omega_ratio == 4.0  # only the best: NaN cycle or not
    assert choose_candidate(cands, 1.0).peak_omega_ratio == 3.0


def test_first_crossing_and_stages():
    times = np.array([0.0, 1.0, 2.0, 3.0])
    occ = np.array([[5.0, 5.0, 5.0], [2.0, 0.5, 0.5], [0.5, 0.5, 0.5], [0.1, 0.1, 0.1]])
    assert first_crossing(times, occ, np.array([1.0, 1.0, 1.0])) == 2.0
    assert math.isnan(first_crossing(times, occ, np.array([0.01, 1.0, 1.0])))
    assert stages_of("r", "n", 5e-6, 10e-6) == [(0.0, "r"), (5e-6, "n")]
    assert stages_of("r", "n", 10e-6, 10e-6) == [(0.0, "r")]


@pytest.fixture(scope="module")
def problem():
    model = load_model(MODELS / "quantum_uhv.yaml")
    lgm = LinearGaussianModel(model)
    oc = model.omega_c_closed_form()
    w0 = 1.5 * oc
    setup = ProblemSetup(w0, 10e-6, 2 * oc, SLEW, initial_covariance(lgm, w0, input_weight=0.1),
                         ExpansionObjective())
    expansion = optimal_switching(lgm, setup, [w0, 0.0], grid_points=6, starts=1, max_iter=10).protocol
    return model, lgm, setup, expansion


def test_spin_up_matches_predicted_recapture_and_the_frame(problem):
    """The pass probability of spin_up is predicted_recapture's on the same times, and the state at
    settle is the lab covariance turned into the rotating frame."""
    model, lgm, setup, expansion = problem
    w0 = setup.omega0_rad_s
    radius = 0.1 * peak_separation_m(model)
    spin = spin_up(lgm, expansion, setup.covariance0, start_s=setup.duration_s, peak_rad_s=1.2 * w0,
                   omega0_rad_s=w0, cooling_s=5e-6, label="t", radii_m=[radius], n_predicted=40)
    p = predicted_recapture(lgm, spin.protocol, setup.covariance0, start_s=setup.duration_s,
                            settle_s=spin.settle_s, radius_m=radius, n=40)
    assert spin.pass_probabilities[0] == pytest.approx(p, rel=1e-12)
    t = frame_transform(float(spin.protocol.theta(spin.settle_s)), w0)
    np.testing.assert_allclose(t @ spin.covariance_at_settle @ t.T, spin.covariances[-1], rtol=1e-9,
                               atol=1e-12 * np.abs(spin.covariances[-1]).max())


def test_cooling_from_the_initial_state_stays_cool(problem):
    """Started from the nominal design's own stationary state, the closed loop is already re-cooled
    (time 0) and stays inside the linear region; from a state 100 times hotter it takes a while."""
    model, lgm, setup, _ = problem
    w0 = setup.omega0_rad_s
    nominal = design_lti_lqg(model, w0, input_weight=0.1)
    modes = normal_modes(model, w0)
    t_inv = np.linalg.inv(frame_transform(0.0, w0))
    p_rot = t_inv @ setup.covariance0 @ t_inv.T
    n0 = GaussianState.from_lab(setup.covariance0, theta_rad=0.0, omega_rad_s=w0,
                                mass_kg=lgm.mass_kg).occupations(modes)
    times = np.linspace(0.0, 40e-6, 81)
    radius = 0.1 * peak_separation_m(model)
    cool = cooling_prediction([(0.0, nominal)], p_rot, modes, 1.1 * n0, times, radius)
    assert cool.time_to_recool_s == 0.0 and cool.inside_at_end > 0.999
    hot = cooling_prediction([(0.0, nominal)], 100 * p_rot, modes, 1.1 * n0, times, radius)
    assert hot.time_to_recool_s > 0.0 or math.isnan(hot.time_to_recool_s)
    assert hot.occupations[0].min() > 50 * n0.min()


def test_search_enumerates_the_candidates(problem):
    """One candidate per peak for the nominal design, one per stage length for the others."""
    model, lgm, setup, expansion = problem
    w0 = setup.omega0_rad_s
    radius = 0.1 * peak_separation_m(model)
    spins = {r: spin_up(lgm, expansion, setup.covariance0, start_s=setup.duration_s, peak_rad_s=r * w0 / 1.5,
                        omega0_rad_s=w0, cooling_s=20e-6, label=str(r), radii_m=[radius, 2 * radius],
                        n_predicted=20) for r in (1.5, 2.0)}
    designs = {(iw, 1.0): design_lti_lqg(model, w0, input_weight=iw) for iw in (0.1, 0.01)}
    modes = normal_modes(model, w0)
    cands = search_candidates(spins, designs, designs[(0.1, 1.0)], nominal_key=(0.1, 1.0),
                              switch_after_s=[5e-6, 10e-6], cooling_s=20e-6, modes=modes,
                              allowed=np.full(3, 1e9), times_s=np.linspace(0, 20e-6, 21), radius_m=radius)
    assert len(cands) == 2 * (1 + 2)
    assert [c.switch_after_s for c in cands[:3]] == [20e-6, 5e-6, 10e-6]
    for c in cands:
        assert c.predicted_time_to_recool_s == 0.0  # everything allowed: re-cooled at once
        assert c.predicted_cycle_time_s == c.settle_time_s
        assert 0 <= c.linear_region_bound <= 1 and 0 <= c.predicted_recapture <= 1


def test_candidate_specs_are_task_payloads_predicted_one_by_one(problem):
    """Each spec pickles (a task of the executor) and predicts what the search predicts for it; its
    recapture is the spin-up pass below the capture radius times the cooling's P(inside) at the end."""
    model, lgm, setup, expansion = problem
    w0 = setup.omega0_rad_s
    radius = 0.1 * peak_separation_m(model)
    spins = {1.5: spin_up(lgm, expansion, setup.covariance0, start_s=setup.duration_s, peak_rad_s=w0,
                          omega0_rad_s=w0, cooling_s=20e-6, label="1.5", radii_m=[radius, 2 * radius],
                          n_predicted=20)}
    designs = {(iw, 1.0): design_lti_lqg(model, w0, input_weight=iw) for iw in (0.1, 0.01)}
    modes = normal_modes(model, w0)
    n0 = GaussianState.from_lab(setup.covariance0, theta_rad=0.0, omega_rad_s=w0,
                                mass_kg=lgm.mass_kg).occupations(modes)
    options = {"nominal_key": (0.1, 1.0), "switch_after_s": [5e-6], "cooling_s": 20e-6, "modes": modes,
               "allowed": 1.1 * n0, "times_s": np.linspace(0, 20e-6, 41), "radius_m": radius}
    specs = candidate_specs(spins, designs, designs[(0.1, 1.0)], **options)
    assert [(s.input_weight, s.switch_after_s, len(s.stages)) for s in specs] == [(0.1, 20e-6, 1),
                                                                                 (0.01, 5e-6, 2)]
    searched = search_candidates(spins, designs, designs[(0.1, 1.0)], **options)
    for spec, expected in zip(specs, searched, strict=True):
        got = predict_candidate(pickle.loads(pickle.dumps(spec)))
        assert got.as_dict() == pytest.approx(expected.as_dict(), rel=1e-12, nan_ok=True)
        cool = cooling_prediction(list(spec.stages), spec.covariance_at_settle, modes, 1.1 * n0,
                                  options["times_s"], radius)
        assert got.predicted_recapture == spins[1.5].pass_probabilities[1] * cool.inside_at_end
        assert got.linear_region_bound == spins[1.5].pass_probabilities[0]


def test_recovery_search_sets_up_the_candidates_and_the_two_plans(problem):
    """The search's specs are candidate_specs of its spin-ups and designs (the nominal design of the
    initial input weight, one recapture design per input weight x filter factor); the optimised plan
    is the chosen candidate's spin-up and stages, the naive one the jump back to omega0 with the
    nominal design."""
    model, lgm, setup, expansion = problem
    w0, oc = setup.omega0_rad_s, model.omega_c_closed_form()
    radius = 0.1 * peak_separation_m(model)
    modes = normal_modes(model, w0)
    options = {"switch_after_s": [5e-6], "cooling_s": 20e-6, "modes": modes, "allowed": np.full(3, 1e9),
               "times_s": np.linspace(0, 20e-6, 21), "radius_m": radius}
    search = recovery_search(lgm, expansion, setup.covariance0, start_s=setup.duration_s, omega_c_rad_s=oc,
                             omega0_rad_s=w0, naive_omega_ratio=1.5, peak_omega_ratios=[1.5, 1.8],
                             nominal_input_weight=0.1, input_weights=[0.1, 0.01],
                             filter_noise_factors=[1.0], capture_radius_m=2 * radius, n_predicted=20,
                             **options)
    assert list(search.spins) == [1.5, 1.8] and list(search.designs) == [(0.1, 1.0), (0.01, 1.0)]
    assert search.spins[1.8].protocol.label == "peak 1.8 Omega_c"
    assert search.naive.protocol.label == "naive: back to omega0"
    np.testing.assert_array_equal(search.nominal.K, design_lti_lqg(model, w0, input_weight=0.1).K)
    spin = spin_up(lgm, expansion, setup.covariance0, start_s=setup.duration_s, peak_rad_s=1.8 * oc,
                   omega0_rad_s=w0, cooling_s=20e-6, label="x", radii_m=[radius, 2 * radius], n_predicted=20)
    np.testing.assert_array_equal(search.spins[1.8].pass_probabilities, spin.pass_probabilities)
    expected = candidate_specs(search.spins, search.designs, search.nominal, nominal_key=(0.1, 1.0),
                               **options)
    assert [(s.peak_omega_ratio, s.input_weight, s.switch_after_s) for s in search.specs] == [
        (s.peak_omega_ratio, s.input_weight, s.switch_after_s) for s in expected]
    assert len(search.specs) == 2 * (1 + 1)
    chosen = predict_candidate(search.specs[-1])  # peak 1.8, the recapture design, 5 us
    plans = search.plans(chosen)
    assert list(plans) == ["optimised", "naive"]
    assert plans["optimised"].spin is search.spins[1.8]
    assert plans["optimised"].stages == ((0.0, search.designs[(0.01, 1.0)]), (5e-6, search.nominal))
    assert plans["naive"].spin is search.naive and plans["naive"].stages == ((0.0, search.nominal),)
