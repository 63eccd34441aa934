"""Heating rates, occupation floors (saddlectl.quantum.heating) and the ground_state study kind."""

import json
import math

import numpy as np
import pytest
from scipy import constants as sc
from testkit import MODELS, STUDIES

from saddlectl import load_model
from saddlectl.control.lqg import design_lti_lqg, rotation_averaged
from saddlectl.errors import ConfigError
from saddlectl.io.datasets import read_dataset
from saddlectl.quantum.heating import (
    backaction_limited_occupation,
    conditional_occupations,
    measurement_rates,
    mode_heating_rates,
    occupation_weight,
    oscillator_heating_rate,
    recoil_comparison,
)
from saddlectl.quantum.normal_modes import normal_modes, normal_modes_of
from saddlectl.studies import runner

MASS = 2.6e-17
STUDY = STUDIES / "ground_state_feasibility.yaml"


@pytest.fixture(scope="module")
def static_modes():
    """A static anisotropic trap (Omega = 0): the modes are the axes, x < y in frequency."""
    w = np.array([1.0e6, 1.5e6, 0.4e6])
    return normal_modes_of(np.diag(MASS * w**2), MASS, 0.0), w


@pytest.fixture(scope="module")
def saddle():
    model = load_model(MODELS / "paper_feedback.yaml", {"gas.pressure": "1e-9 mbar"})
    omega = 1.5 * model.omega_c_closed_form()
    return model, omega, normal_modes(model, omega)


def kalman_1d(omega, force_psd, imprecision_psd):
    """Closed form of the 1-D Kalman-Bucy Riccati equation: (occupation, det of the x-p covariance).

    With P = [[a, b], [b, c]] (x [m], v [m/s]): b = -w^2 V + sqrt(w^4 V^2 + S V / m^2) (written
    without the cancellation), a = sqrt(2 V b), c = w^2 a + a b / V.
    """
    v = imprecision_psd
    g = force_psd * v / MASS**2
    b = g / (omega**2 * v + math.sqrt(omega**4 * v**2 + g))
    a = math.sqrt(2 * v * b)
    c = omega**2 * a + a * b / v
    n = (MASS * omega * a + MASS * c / omega) / (2 * sc.hbar) - 0.5
    return n, MASS**2 * (a * c - b**2)


def test_heating_and_measurement_rates_of_static_oscillators(static_modes):
    modes, w = static_modes
    s = np.array([1e-40, 2e-40, 8e-40])
    np.testing.assert_allclose(mode_heating_rates(modes, s, rotating=False),
                               s / (2 * MASS * sc.hbar * w), rtol=1e-12)
    np.testing.assert_allclose(oscillator_heating_rate(s, mass_kg=MASS, omega_rad_s=w),
                               s / (2 * MASS * sc.hbar * w), rtol=1e-15)
    # a quantum-limited detector (S_imp S_ba = hbar^2/4) measures at its backaction heating rate
    v = sc.hbar**2 / (4 * s)
    np.testing.assert_allclose(measurement_rates(modes, v, rotating=False),
                               s / (2 * MASS * sc.hbar * w), rtol=1e-12)
    # x_zpf^2 / (4 S_imp) for any imprecision
    np.testing.assert_allclose(measurement_rates(modes, 3 * v, rotating=False),
                               sc.hbar / (2 * MASS * w) / (4 * 3 * v), rtol=1e-12)
    with pytest.raises(ConfigError, match="force_psd_N2_s: expected a non-negative"):
        mode_heating_rates(modes, [1.0, -1.0, 0.0])
    with pytest.raises(ConfigError, match="omega_rad_s: expected frequencies > 0"):
        oscillator_heating_rate(1.0, mass_kg=MASS, omega_rad_s=0.0)


def test_saddle_heating_rates_turn_average_and_energy_balance(saddle):
    model, _, modes = saddle
    s = model.recoil_force_psd_two_sided  # S_x != S_y (polarisation)
    rates = mode_heating_rates(modes, s)
    np.testing.assert_allclose(rates, mode_heating_rates(modes, rotation_averaged(s), rotating=False),
                               rtol=1e-12)
    assert np.all(rates > 0)  # also for the negative-energy slow transverse mode
    assert modes.krein_signs[0] == -1
    # d<H'>/dt = tr(M D)/2 = sum_i S'_i / (2 m) = sum_k s_k hbar nu_k dn_k/dt, whatever S is
    energy_rate = np.sum(modes.krein_signs * sc.hbar * modes.frequencies_rad_s * rates)
    assert energy_rate == pytest.approx(np.sum(rotation_averaged(s)) / (2 * model.mass_kg),
                                        rel=1e-9)
    np.testing.assert_allclose(mode_heating_rates(modes, 2 * s), 2 * rates, rtol=1e-14)


@pytest.mark.parametrize("eta", [1.0, 0.3, 0.01])
@pytest.mark.parametrize("strength", [1e-9, 1e-6, 1e-3, 1.0, 30.0])
def test_conditional_occupation_matches_the_1d_closed_form(static_modes, eta, strength):
    """Exact Riccati floor for weak and strong measurement; pure state at eta = 1."""
    modes, w = static_modes
    # strength = Gamma_ba / omega of the x oscillator, the same backaction PSD on every axis
    s = strength * 2 * MASS * sc.hbar * w[0] ** 2 * np.ones(3)
    v = sc.hbar**2 / (4 * eta * s)
    res = conditional_occupations(modes, force_psd_N2_s=s, imprecision_psd_m2_s=v, rotating=False)
    for k in range(3):
        n, det = kalman_1d(w[k], s[k], v[k])
        assert res.occupations[k] == pytest.approx(n, rel=1e-7, abs=1e-10)
        if eta == 1.0:
            assert det == pytest.approx(sc.hbar**2 / 4, rel=1e-9)  # the conditional state is pure
    np.testing.assert_allclose(res.effective_efficiencies, eta, rtol=1e-12)
    np.testing.assert_allclose(res.weak_measurement_occupations, backaction_limited_occupation(eta),
                               rtol=1e-12, atol=1e-15)
    if strength <= 1e-2:  # weak measurement: the rotating-wave formula holds to O(strength)
        np.testing.assert_allclose(res.occupations, res.weak_measurement_occupations,
                                   atol=2 * strength)
    else:  # strong measurement squeezes the conditional state: the floor lies above the formula
        assert np.all(res.occupations > res.weak_measurement_occupations + 1e-3)


def test_conditional_occupation_is_the_lti_kalman_floor(saddle):
    """With the LTI design's noise model (arithmetic turn averages) it is its filter covariance."""
    model, omega, modes = saddle
    design = design_lti_lqg(model, omega)
    a, _ = model.rotating_frame_matrices(omega)
    force, imp = model.force_psd_two_sided, model.imprecision_psd_two_sided
    lti = conditional_occupations(modes, force_psd_N2_s=rotation_averaged(force),
                                  imprecision_psd_m2_s=rotation_averaged(imp), state_matrix=a,
                                  rotating=False)
    np.testing.assert_allclose(lti.occupations, modes.occupations(design.P), rtol=1e-6)
    # the default state matrix (H' and the lab-frame drag) is the model's linearisation
    exact = conditional_occupations(modes, force_psd_N2_s=force, imprecision_psd_m2_s=imp,
                                    state_matrix=a)
    default = conditional_occupations(modes, force_psd_N2_s=force, imprecision_psd_m2_s=imp,
                                      damping_rate_per_s=model.damping_rate_per_s)
    np.testing.assert_allclose(default.occupations, exact.occupations, rtol=1e-9)
    # at 1e-9 mbar (recoil only) with eta = 1 %: the lab-fixed information averages as 1/V, so
    # the transverse floor is (1/sqrt(eta) - 1)/2; the LTI model's arithmetic average of V loses a
    # factor (S_x + S_y)^2 / (4 S_x S_y) = 9/8 in eta (S_y = 2 S_x, x polarisation)
    eta = 0.01
    np.testing.assert_allclose(exact.occupations[:2], backaction_limited_occupation(eta), rtol=3e-3)
    np.testing.assert_allclose(lti.occupations[:2], backaction_limited_occupation(eta / 1.125),
                               rtol=3e-3)
    # the axial mode heats by recoil about as fast as it oscillates (0.84 nu_z; 1.08 nu_z with the
    # plane-wave weight 7/5 before issue 28): with ideal detection (eta = 1)
    # the weak-measurement formula says n = 0, the conditional state is squeezed and n ~ 0.25
    # (0.33 with the plane-wave axial recoil weight 7/5; in the focus it is 2/5 + (k_z/k)^2 = 1.089,
    # issue 28)
    recoil = model.recoil_force_psd_two_sided
    ideal = conditional_occupations(modes, force_psd_N2_s=recoil,
                                    imprecision_psd_m2_s=sc.hbar**2 / (4 * recoil))
    assert ideal.heating_rates_quanta_per_s[2] > 0.5 * modes.frequencies_rad_s[2]
    np.testing.assert_allclose(ideal.weak_measurement_occupations, 0.0, atol=1e-12)
    assert ideal.occupations[2] == pytest.approx(0.2522, abs=1e-3)
    assert np.all(ideal.occupations[:2] < 2e-3)  # weak measurement: ~ (Gamma / nu)^2


def test_occupation_weight_counts_quanta(saddle):
    model, omega, modes = saddle
    cov = design_lti_lqg(model, omega).closed_loop_covariance()[:6, :6]
    n = modes.occupations(cov)
    assert np.trace(occupation_weight(modes) @ cov) - 1.5 == pytest.approx(n.sum(), rel=1e-10)
    w1 = occupation_weight(modes, mode_weights=(0, 1, 0))
    assert np.trace(w1 @ cov) - 0.5 == pytest.approx(n[1], rel=1e-10)
    w = occupation_weight(modes, coordinates="canonical")  # positive definite (in scaled units)
    d = np.sqrt(np.diag(w))
    assert np.all(np.linalg.eigvalsh(w / np.outer(d, d)) > 1e-6)
    with pytest.raises(ConfigError, match="mode_weights: expected 3 values"):
        occupation_weight(modes, mode_weights=(1, -1, 0))


def test_backaction_limited_occupation():
    np.testing.assert_allclose(backaction_limited_occupation([1.0, 1 / 9, 0.25]), [0, 1, 0.5],
                               atol=1e-15)
    with pytest.raises(ConfigError, match=r"efficiency: expected values in \(0, 1\]"):
        backaction_limited_occupation(0.0)


def test_recoil_comparison_hand_formulas(saddle):
    model, _, modes = saddle
    tweezer = load_model(MODELS / "paper_feedback.yaml", {"beam.modes": [{"p": 0, "l": 0,
                                                                          "amplitude": 1.0}]})
    a_tw, _ = tweezer.rotating_frame_matrices(0.0)
    w_tw = np.sqrt(-np.diag(a_tw[3:, :3]))
    s_tw, s_sd = tweezer.recoil_force_psd_two_sided, model.recoil_force_psd_two_sided
    # on the axis only LG00 carries intensity: 1 / (1 + 2 * 0.75^2) of the normalised power
    np.testing.assert_allclose(s_sd / s_tw, 1 / (1 + 2 * 0.75**2), rtol=1e-9)
    cmp = recoil_comparison(modes, saddle_recoil_psd_N2_s=s_sd, tweezer_frequencies_rad_s=w_tw,
                            tweezer_recoil_psd_N2_s=s_tw)
    axis = s_tw / (2 * model.mass_kg * sc.hbar * w_tw)
    np.testing.assert_allclose(cmp.tweezer_axis_quanta_per_s, axis, rtol=1e-12)
    np.testing.assert_allclose(cmp.tweezer_same_power_quanta_per_s,
                               [axis[:2].mean(), axis[:2].mean(), axis[2]], rtol=1e-12)
    nu = modes.frequencies_rad_s
    # omega^2 and the recoil PSD scale with the power: rate(P') = rate(P) * nu / omega
    np.testing.assert_allclose(cmp.tweezer_same_frequency_quanta_per_s,
                               [np.mean(axis[:2] * nu[0] / w_tw[:2]),
                                np.mean(axis[:2] * nu[1] / w_tw[:2]), axis[2] * nu[2] / w_tw[2]],
                               rtol=1e-12)
    # the saddle's axial motion is that of an LG00 tweezer of 1/2.125 the power: same frequency,
    # same recoil heating
    assert cmp.same_frequency_ratio[2] == pytest.approx(1.0, rel=1e-8)
    assert cmp.same_frequency_power_factors[2] == pytest.approx(1 / (1 + 2 * 0.75**2), rel=1e-8)
    assert np.all(cmp.same_power_ratio > 1)


def test_ground_state_study_with_monte_carlo(tmp_path):
    """A 2 x 2 grid with the Monte Carlo path on; the statistical check is at 4 sigma (fixed seed)."""
    over = {"params.n_pressure": 2, "params.n_efficiency": 2, "params.pressure_start": "1e-9 mbar",
            "params.pressure_stop": "1e-6 mbar", "params.efficiency_start": 0.3,
            "params.designs": ["periodic"], "params.input_weights": [1e-3],
            "params.monte_carlo": {"enabled": True, "points": [["1e-9 mbar", 1.0]],
                                   "n_particles": 96, "duration_s": 60e-6, "warmup_s": 5e-6}}
    prepared = runner.prepare(STUDY, over, smoke=True)
    folder = runner.run(prepared, tmp_path, show_progress=False)
    summary = json.loads((folder / "summary.json").read_text())
    ds = read_dataset(folder / "results.nc")
    best = summary["min_occupation_per_mode"]
    assert set(best) == {"slow_transverse", "fast_transverse", "axial"}
    for mode, entry in best.items():
        assert entry["occupation"] >= entry["floor_occupation"] > 0, mode
        assert entry["pressure_Pa"] == pytest.approx(1e-7) and entry["efficiency"] == 1.0
    assert best["slow_transverse"]["occupation"] < 0.1  # ground state of the transverse modes
    rates = summary["recoil_heating_quanta_per_s"]
    assert set(rates) == {"saddle", "tweezer_same_power", "tweezer_same_frequency"}
    assert all(len(v) == 3 for v in rates.values())
    # gas heating is linear in p (free-molecular) and equals recoil heating at the crossover
    gas = ds["gas_heating_rate_quanta_per_s"].values
    p = ds["pressure_Pa"].values
    cross = np.array(summary["gas_recoil_crossover_pressure_Pa"])
    np.testing.assert_allclose(gas[0] * cross / p[0], ds["recoil_heating_rate_quanta_per_s"].values,
                               rtol=1e-3)
    (mc,) = summary["monte_carlo"]
    assert mc["status"] == "ok" and mc["survived"] == 1.0
    assert np.all(np.abs(mc["deviation_sigma"]) < 4), mc
    assert np.all(np.array(mc["sigma"]) > 0)
    assert sorted(f.name for f in folder.glob("*.png")) == ["ground_state_cuts.png",
                                                          "ground_state_map.png",
                                                          "recoil_heating.png"]


@pytest.mark.parametrize(("override", "needles"), [
    ({"params.pressure_start": "1e-2 mbar"}, ["params.pressure_stop", "below pressure_start"]),
    ({"params.monte_carlo.points": [["1 mbar", 1.0]]}, ["params.monte_carlo", "points.0",
                                                        "outside the grid"]),
    ({"params.efficiency_start": 0.5, "params.efficiency_stop": 0.5},
     ["params.n_efficiency", "needs n_efficiency = 1"]),
    ({"params.designs": ["mpc"]}, ["params.designs.0"]),
    ({"params.efficiency_stop": 2.0}, ["params.efficiency_stop"]),
    ({"params.omega_ratio": 0.9}, ["params.omega_ratio"]),
    ({"params.monte_carlo.warmup_s": 1.0}, ["params.monte_carlo", "warmup_s"]),
    ({"params.pressure_stop": "3 kg"}, ["params.pressure_stop", "[mass]"]),
])
def test_bad_parameters_name_the_key(override, needles):
    with pytest.raises(ConfigError) as info:
        runner.prepare(STUDY, override, smoke=True)
    for needle in needles:
        assert needle in str(info.value), str(info.value)
