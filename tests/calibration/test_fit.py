"""saddlectl.calibration.fit_records on simulated traces of a hidden truth (tests/calibration/conftest.py)."""

from __future__ import annotations

import numpy as np
import pytest
from calibration_records import (
    FLOORS_V2_PER_HZ,
    GAINS_V_PER_M,
    SETUP,
    TRUTH,
    omega_rad_s,
    simulate_records,
    start_model,
)
from scipy import stats

from saddlectl.calibration import fit_records
from saddlectl.errors import ConfigError, ConfigWarning
from saddlectl.model import load_model

TRUE_VALUES = {"laser.power": TRUTH["laser.power"], "gas.pressure": TRUTH["gas.pressure"]}


def _pulls(fit) -> dict:
    """(estimate - truth) / stderr of every fitted value with a known truth."""
    out = {k: (fit.parameters[k].value - v) / fit.parameters[k].stderr for k, v in TRUE_VALUES.items()}
    for k, c in enumerate("xyz"):
        g, n = fit.detector_gain_V_per_m[c], fit.imprecision_V2_per_hz[c]
        out[f"gain.{c}"] = (g.value - GAINS_V_PER_M[k]) / g.stderr
        out[f"floor.{c}"] = (n.value - FLOORS_V2_PER_HZ[k]) / n.stderr
    return out


def test_recovers_the_hidden_truth_within_its_errors(linear_fit):
    fit = linear_fit(0)
    assert fit.status == "converged"
    pulls = _pulls(fit)
    # 10 values, each within 4 sigma (a false alarm 6e-5 each for a correct fit)
    assert max(abs(p) for p in pulls.values()) < 4.0, pulls
    # the start was off by more than the errors: the fit moved
    assert abs(fit.parameters["laser.power"].value - 0.5) > 10 * fit.parameters["laser.power"].stderr
    assert fit.degenerate == []
    assert all(t["ok"] for t in fit.goodness_of_fit)
    truth = load_model(SETUP, TRUTH)
    d = fit.derived["damping_rate_per_s"]
    assert abs(d.value - truth.damping_rate_per_s) < 4 * d.stderr


def test_joint_fit_of_two_records_shrinks_the_errors(linear_records, linear_fit):
    one = linear_fit(1)
    two = fit_records(start_model(), linear_records[1:3], omega_rad_s=omega_rad_s())
    ratio = two.parameters["gas.pressure"].stderr / one.parameters["gas.pressure"].stderr
    assert ratio == pytest.approx(1 / np.sqrt(2), rel=0.15)  # information adds; 15 %: the estimate moved
    assert max(abs(p) for p in _pulls(two).values()) < 4.0


def test_inverted_y_channel_is_read_from_the_sense_of_rotation(linear_records):
    """The x-y cross-spectrum of the rotating trap is imaginary, its sign the sense of rotation: a
    y channel of inverted polarity is seen and its gain comes out negative (the same record with
    V_y -> -V_y, the statistics of a gain -g_y)."""
    from saddlectl.io.detector_data import check_record

    rec = linear_records[0]
    flipped = check_record({"sample_rate_hz": rec.sample_rate_hz, "x": rec.channels["x"],
                            "y": -rec.channels["y"], "z": rec.channels["z"]}, source="inverted y")
    fit = fit_records(start_model(), [flipped], omega_rad_s=omega_rad_s())
    assert fit.status == "converged"
    g = fit.detector_gain_V_per_m
    assert g["x"].value > 0 and g["z"].value > 0
    assert abs(g["y"].value + GAINS_V_PER_M[1]) < 4 * g["y"].stderr


@pytest.mark.slow
def test_coverage_of_the_95_percent_intervals_50_realisations():
    """60 records, 120 intervals of power and pressure: covered within the two-sided 3-sigma
    binomial bounds of 95 % (p = 0.00135 each side)."""
    records = simulate_records(n_records=60, duration_s=12e-3, seed=2902)
    covered = []
    for record in records:
        fit = fit_records(start_model(), [record], omega_rad_s=omega_rad_s())
        covered += [abs(p) < 1.959964 for k, p in _pulls(fit).items() if k in TRUE_VALUES]
    n = len(covered)
    lo, hi = stats.binom.ppf(0.00135, n, 0.95), stats.binom.isf(0.00135, n, 0.95)
    print(f"coverage of the 95 % intervals: {sum(covered)}/{n} (3-sigma bounds {lo:g}..{hi:g})")
    assert lo <= sum(covered) <= hi, (sum(covered), n, lo, hi)


def test_technical_noise_pointing_is_part_of_the_model():
    pointing = {"noise.pointing.psd": 5e-24}  # white, lab x and y: ~1.8x the transverse PSD
    truth = {**TRUTH, **pointing}
    records = simulate_records(n_records=1, duration_s=12e-3, seed=2903, truth=truth)
    with_noise = fit_records(load_model(SETUP, {"gas.pressure": "10 mbar", **pointing}), records,
                             omega_rad_s=omega_rad_s())
    assert with_noise.status == "converged"
    assert max(abs(p) for p in _pulls(with_noise).values()) < 4.0
    # the same data fitted without the pointing noise in the model: the extra transverse motion
    # is taken for detector gain, x and y come out biased far beyond their errors (z is unmoved)
    without = fit_records(start_model(), records, omega_rad_s=omega_rad_s())
    pulls = _pulls(without)
    assert min(pulls["gain.x"], pulls["gain.y"]) > 4.0, pulls
    assert abs(pulls["gain.z"]) < 4.0, pulls


def test_full_nonlinear_plant_within_errors_and_the_amplitude_shift():
    """On the full plant the thermal motion samples the trap's anharmonicity: a relative shift of
    the stiffness of order <x^2> / w0^2 (~0.5 % here) that the linearised model reads as power.
    The power is recovered within 4 sigma plus 1.5 % (the shift), the rest within 4 sigma."""
    records = simulate_records(n_records=1, duration_s=12e-3, seed=2904, plant="full")
    fit = fit_records(start_model(), records, omega_rad_s=omega_rad_s())
    pulls = _pulls(fit)
    power = fit.parameters["laser.power"]
    assert abs(power.value - TRUTH["laser.power"]) < 4 * power.stderr + 0.015 * TRUTH["laser.power"]
    assert max(abs(p) for k, p in pulls.items() if k != "laser.power") < 4.0, pulls


def test_degenerate_combination_is_named(linear_records):
    """Every optical force is proportional to the power, so the motion depends on P / m; the gas
    damping on p / m (radius fixed); the force noise over m^2 scales as 1 / m, taken up by the
    gains. Power, pressure and density scaled together leave the spectra unchanged: the fit names
    that direction (exponents 1, 1, 1 and 1/2 for the gains)."""
    fit = fit_records(start_model(), linear_records[:1], omega_rad_s=omega_rad_s(),
                      free=["laser.power", "gas.pressure", "particle.density"])
    assert len(fit.degenerate) == 1, fit.degenerate
    found = fit.degenerate[0]
    assert {"laser.power", "gas.pressure", "particle.density"} <= set(found["keys"])
    exps = found["exponents"]
    assert exps["laser.power"] == pytest.approx(exps["particle.density"], rel=0.05)
    assert exps["detector_gain.x"] == pytest.approx(0.5 * exps["gas.pressure"], rel=0.05)
    assert "fix one of them" in found["separate_by"]


def test_radius_is_not_degenerate_with_the_scattering_force(linear_records):
    """With the radius free (the mass follows at fixed density) the scattering force, relative to
    the gradient force, grows as r^3 and moves the axial mode: the data determine the radius."""
    fit = fit_records(start_model(), linear_records[:1], omega_rad_s=omega_rad_s(),
                      free=["laser.power", "gas.pressure", "particle.radius"])
    assert fit.degenerate == []
    r = fit.parameters["particle.radius"]
    assert abs(r.value - 150e-9) < 4 * r.stderr and r.stderr < 0.05 * r.value


def test_bootstrap_spread_agrees_with_the_information(linear_records):
    fit = fit_records(start_model(), linear_records[:1], omega_rad_s=omega_rad_s(), n_bootstrap=30,
                      seed=4)
    for key in TRUE_VALUES:
        ratio = fit.bootstrap["stderr"][key] / fit.parameters[key].stderr
        # the spread of 30 draws has a relative sigma 1 / sqrt(58) = 0.13: within 4 sigma
        assert abs(ratio - 1) < 4 * 0.13, (key, ratio)


# ------------------------------------------------------------------------------ bad input
def test_omega_without_a_stable_trap_is_refused(linear_records):
    model = start_model()
    with pytest.raises(ConfigError, match=r"--omega-hz: got .* no stable trap"):
        fit_records(model, linear_records[:1], omega_rad_s=0.5 * model.omega_c_closed_form())


@pytest.mark.parametrize(("key", "match"), [("laser.polarization", "expected a numeric setup value"),
                                            ("laser.colour", "is not a key of the setup"),
                                            ("beam.modes.7.amplitude", "is not a key of the setup")])
def test_free_key_that_is_not_numeric_is_refused(linear_records, key, match):
    with pytest.raises(ConfigError, match=rf"--free: .*{match}"):
        fit_records(start_model(), linear_records[:1], omega_rad_s=omega_rad_s(), free=[key])


def test_record_too_short_for_the_peaks_is_refused(linear_records):
    rec = linear_records[0]
    from saddlectl.io.detector_data import check_record

    short = check_record({"sample_rate_hz": rec.sample_rate_hz,
                          **{c: v[:2000] for c, v in rec.channels.items()}}, source="short")
    with pytest.raises(ConfigError, match="short: record too short to resolve the peaks"):
        fit_records(start_model(), [short], omega_rad_s=omega_rad_s())


@pytest.mark.slow
def test_vectorial_truth_fitted_with_the_paraxial_model_is_flagged():
    """A real lens (vectorial focus, no aperture) gives other mode frequencies per power than the
    paraxial model: the paraxial fit cannot place every peak and the goodness-of-fit test says so;
    a paraxial truth of the same setup on the same seed fits."""
    base = {"forces.scattering": False, "laser.polarization": "circular"}
    lens = {**base, **TRUTH, "beam.focusing.model": "vectorial", "beam.focusing.aperture": False}
    paraxial = load_model(SETUP, {**base, "gas.pressure": "10 mbar"})
    records = simulate_records(n_records=1, duration_s=12e-3, seed=2906, truth=lens)
    with pytest.warns(ConfigWarning, match="calibration: .*fits badly"):
        fit = fit_records(paraxial, records, omega_rad_s=omega_rad_s())
    assert "fits badly" in fit.status
    assert any(not t["ok"] for t in fit.goodness_of_fit)
    control = simulate_records(n_records=1, duration_s=12e-3, seed=2906, truth={**base, **TRUTH})
    assert fit_records(paraxial, control, omega_rad_s=omega_rad_s()).converged


# ------------------------------------------------------------------------------ cross-talk matrix
def _in_gauge(g: np.ndarray) -> np.ndarray:
    """``g`` with its lab x, y columns turned about z until entry (x, y) vanishes and (x, x) > 0:
    the convention of the fit (time-averaged spectra do not change under that rotation)."""
    alpha = np.arctan2(g[0, 1], g[0, 0])
    rot = np.eye(3)
    rot[:2, :2] = [[np.cos(alpha), -np.sin(alpha)], [np.sin(alpha), np.cos(alpha)]]
    out = g @ rot
    return out * np.where(out[np.argmax(np.abs(out[:, 2])), 2] < 0, [1, 1, -1], 1)


def test_time_averaged_spectra_are_invariant_under_rotations_about_z():
    """What leaves the lab xy block of a cross-talk matrix undetermined up to a rotation, and the
    z column up to its sign (the gauge the fit fixes)."""
    from saddlectl.calibration.spectra import position_csd_m2_per_hz

    f = np.linspace(50e3, 1.1e6, 400)
    s = position_csd_m2_per_hz(start_model(), omega_rad_s(), f)
    scale = np.max(np.abs(s))
    assert np.max(np.abs(s[:, 0, 0] - s[:, 1, 1])) < 1e-9 * scale
    assert np.max(np.abs(s[:, 0, 1].real)) < 1e-9 * scale  # S_xy imaginary: the sense of rotation
    coherence = np.abs(s[:, 0, 1]) ** 2 / (s[:, 0, 0] * s[:, 1, 1]).real
    assert coherence.max() > 0.3  # x and y are coherent: not independent channels
    assert np.max(np.abs(s[:, :2, 2])) < 1e-9 * scale


def test_cross_talk_matrix_is_recovered_within_its_errors(cross_talk_record):
    fit = fit_records(start_model(), cross_talk_record, omega_rad_s=omega_rad_s(), cross_talk=True)
    assert fit.status == "converged"
    g = fit.detector_gain_V_per_m
    truth = _in_gauge(np.array([[2.0e5, 0.3e5, -0.2e5], [-0.25e5, 3.0e5, 0.15e5],
                                [0.1e5, -0.12e5, 1.0e5]]))  # conftest.CROSS_TALK_V_PER_M
    free = g.stderr > 0
    assert np.count_nonzero(free) == 8 and g.value[0, 1] == 0.0
    pulls = (g.value - truth)[free] / g.stderr[free]
    # 8 entries, each within 4 sigma (false alarm 6e-5 each)
    assert np.max(np.abs(pulls)) < 4.0, pulls
    # the leaks between z and the transverse axes are resolved (> 4 sigma from zero); the yx entry
    # is only weakly determined (x and y are coherent), so it is not asked for
    for i, j in ((0, 2), (1, 2), (2, 0), (2, 1)):
        assert abs(g.value[i, j]) > 4 * g.stderr[i, j], (i, j, g)
    for key, value in TRUE_VALUES.items():
        e = fit.parameters[key]
        assert abs(e.value - value) < 4 * e.stderr, (key, e)
    doc = fit.to_json()["detector_gain_V_per_m"]
    assert doc["rows"] == ["x", "y", "z"] and np.shape(doc["value"]) == (3, 3)


def test_diagonal_fit_of_a_cross_talk_record_is_flagged(cross_talk_record):
    with pytest.warns(ConfigWarning, match="calibration: .*fits badly"):
        fit = fit_records(start_model(), cross_talk_record, omega_rad_s=omega_rad_s())
    assert "fits badly" in fit.status
