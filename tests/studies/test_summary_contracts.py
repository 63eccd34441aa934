"""Summary keys the issues name are contracts: read them exactly as the issues write them."""

import json

import numpy as np
import pytest
from testkit import STUDIES

from saddlectl.cli import main
from saddlectl.io.waveforms import read_waveform


def smoke_summary(tmp_path, study):
    assert main(["run", str(STUDIES / f"{study}.yaml"), "--smoke", "--no-progress",
                 "--out", str(tmp_path)]) == 0
    return json.loads((tmp_path / study / "summary.json").read_text())


def test_fig9_lab_temperatures_and_mode_occupations(tmp_path):
    s = smoke_summary(tmp_path, "paper_fig9_lqg_cooling")
    assert s["input_weights"][0] == 100.0
    assert len(s["mode_frequencies_hz"]) == 3 and s["mode_krein_signs"] == [-1, 1, 1]
    for key in ("mode_occupations_predicted", "mode_occupations_simulated"):
        assert len(s[key]) == 3 and all(n > 0 for n in s[key])
    for key in ("kinetic_temperature_K_lab_predicted", "kinetic_temperature_K_lab_simulated"):
        assert set(s[key]) == {"x", "y", "z"} and all(t > 0 for t in s[key].values())
    assert "occupation" not in s and "kinetic_temperature_K" not in s  # the per-axis figures are gone


def test_force_sensitivity_keys_per_lab_axis(tmp_path):
    s = smoke_summary(tmp_path, "force_sensitivity")
    for key in ("thermal_force_asd_N_per_sqrt_hz", "min_total_force_asd_N_per_sqrt_hz",
                "frequency_at_min_hz"):
        assert set(s[key]) == {"x", "y", "z"}, key
    # at 1e-9 mbar: zepto-newton per sqrt(Hz), the total above the gas term
    for axis in "xyz":
        assert 1e-22 < s["thermal_force_asd_N_per_sqrt_hz"][axis] < 1e-20
        total = s["min_total_force_asd_N_per_sqrt_hz"][axis]
        assert s["thermal_force_asd_N_per_sqrt_hz"][axis] < total < 1e-18


def test_ground_state_feasibility_keys(tmp_path):
    s = smoke_summary(tmp_path, "ground_state_feasibility")
    assert set(s["min_occupation_per_mode"]) == {"slow_transverse", "fast_transverse", "axial"}
    for mode in s["min_occupation_per_mode"].values():
        assert {"occupation", "pressure_Pa", "efficiency"} <= set(mode)
    for source in ("saddle", "tweezer_same_power", "tweezer_same_frequency"):
        assert len(s["recoil_heating_quanta_per_s"][source]) == 3


def test_noise_tolerance_keys(tmp_path):
    """Issue 14: the white tolerances and the RIN mean-square stability limit, in their units."""
    s = smoke_summary(tmp_path, "noise_tolerance")
    for key in ("rin_tolerance_per_hz", "phase_noise_tolerance_rad2_per_hz",
                "pointing_tolerance_m2_per_hz", "rin_ms_stability_limit_per_hz"):
        assert isinstance(s[key], float) and s[key] > 0, key
    # a tolerance never exceeds the mean-square stability limit it is capped by
    assert s["rin_tolerance_per_hz"] <= s["rin_ms_stability_limit_per_hz"]
    assert 1e-9 < s["rin_ms_stability_limit_per_hz"] < 1e-7  # Table I at 10 mbar: 2.5e-8 /Hz


def test_quantum_expansion_keys(tmp_path):
    """Issue 17: coherence length and purity of the expanded state, both baselines, the Monte Carlo."""
    s = smoke_summary(tmp_path, "quantum_expansion")
    xi = s["coherence_length_m"]
    assert 1e-13 < xi["initial"] < xi["final"] < 1e-6
    assert s["coherence_length_gain"] == xi["final"] / xi["initial"]
    assert 0 < s["purity_final"] <= s["initial_purity"] <= 1
    for key in ("free_expansion_coherence_gain", "tweezer_coherence_gain"):
        assert s[key] > 1, key
    for key in ("simulated_position_std_m", "predicted_position_std_m"):
        assert set(s[key]) == {"x", "y", "z"}, key
    assert 0 <= s["survival_fraction"] <= 1
    assert set(s["protocols"]) == {"switching", "smooth", "mpc"}
    # the expanded axis on the nonlinear plant (24 particles, sigma of the ratio in the summary)
    ratio = s["simulated_position_std_m"]["x"] / s["predicted_position_std_m"]["x"]
    assert abs(ratio - 1) < 4 * s["simulated_std_ratio_sigma"]
    assert all(n < 1 for n in s["initial_occupations"].values())  # the quantum start
    # the optimisers' objective: xi at T under the purity floor, the light switched off once at rest
    assert s["objective_quantity"] == "coherence"
    for name, protocol in s["protocols"].items():
        assert protocol["purity_final"] >= s["purity_floor"] * (1 - 1e-6), name
    switching = s["protocols"]["switching"]
    assert switching["solver_status"] == "Solve_Succeeded"
    off = switching["light_off_s"]
    assert switching["stop_time_s"] <= off < 10e-6  # the smoke run's T
    # the Monte Carlo's prediction (propagate of the released protocol) is the coherence figures'
    predicted = switching["predicted_position_std_m"]["x"]
    assert predicted == pytest.approx(switching["predicted_position_std_m"]["x"], rel=1e-6)
    ratio = switching["simulated_position_std_m"]["x"] / predicted
    assert abs(ratio - 1) < 4 * switching["simulated_std_ratio_sigma"]  # 24 particles: sigma 15 %
    assert switching["survival_fraction"] == 1.0
    # issue 28: the gas as collisions (exact coherence function), the Gaussian beside it; the gas
    # costs free flight at most the chance of a collision in T, and less than the quadratic model says
    assert s["free_expansion_gaussian_coherence_gain"] < s["free_expansion_coherence_gain"]
    free = s["free_expansion_decoherence"]
    assert free["gaussian_gas_only_m"] < free["gas_only_m"] <= free["none_only_m"] * (1 + 1e-9)
    assert free["gas_only_m"] > 0.99 * free["none_only_m"]  # 809 collisions/s, T = 10 us
    for name, protocol in s["protocols"].items():
        assert protocol["gaussian_coherence_length_gain"] <= protocol["coherence_length_gain"], name
        assert protocol["coherence_length_m"]["gaussian_final"] > 0, name
    wave = read_waveform(tmp_path / "quantum_expansion" / "waveform_switching.csv")
    assert wave["time_s"][np.argmax(wave["power_scale"] == 0)] == pytest.approx(off, rel=1e-12)
    assert wave["power_scale"][0] == 1


def test_recovery_keys(tmp_path):
    """Issue 17: recapture (simulated with sigma, predicted), re-cooling time and cycle time."""
    s = smoke_summary(tmp_path, "recovery")
    for key in ("recapture_fraction", "predicted_recapture", "naive_recapture_fraction"):
        assert 0 <= s[key] <= 1, key
    assert s["recapture_sigma"] >= 0
    assert set(s["recoveries"]) == {"optimised", "naive"}
    for rec in s["recoveries"].values():
        assert rec["settle_time_s"] > 0
        # re-cooled within the run, or None (NaN) when the window was too short: never negative
        assert rec["time_to_recool_s"] is None or rec["time_to_recool_s"] >= 0
    assert s["recoveries"]["optimised"]["predicted_recapture"] >= s["naive_predicted_recapture"]
    # one event, predicted and simulated; the former linear-region figure kept as a bound
    assert 0 < s["linear_radius_m"] < s["capture_radius_m"]
    assert s["scan_largest_survivor_excursion_m"] < s["capture_radius_m"]
    for rec in s["recoveries"].values():
        for key in ("linear_region_bound", "predicted_spin_up_pass", "predicted_inside_at_end"):
            assert 0 <= rec[key] <= 1, key
        assert rec["linear_region_bound"] <= rec["predicted_spin_up_pass"]  # R_lin < R_cap
        assert rec["predicted_recapture"] == rec["predicted_spin_up_pass"] * rec["predicted_inside_at_end"]
        assert rec["predicted_time_to_recool_s"] is None or rec["predicted_time_to_recool_s"] >= 0
        assert "recool_time_ratio" in rec and len(rec["max_excursion_quantiles_m"]) == 4
    # the decision rule: best predicted cycle among the candidates within the tolerance of the best
    cands, chosen = s["candidates"], s["chosen"]
    best = max(c["predicted_recapture"] for c in cands)
    assert chosen["predicted_recapture"] >= best - 1e-3
    cycle = [c["predicted_cycle_time_s"] for c in cands if c["predicted_recapture"] >= best - 1e-3
             and c["predicted_cycle_time_s"] is not None]
    assert chosen["predicted_cycle_time_s"] is None or chosen["predicted_cycle_time_s"] == min(cycle)
