"""Protocols and baselines compared in quantum units (saddlectl.protocols.comparison)."""

import dataclasses
import math

import numpy as np
import pytest
import scipy.constants as sc
from testkit import MODELS

from saddlectl.linear.gaussian import LinearGaussianModel, velocity_noise
from saddlectl.model import load_model
from saddlectl.physics.decoherence import quadratic_decoherence_function
from saddlectl.protocols.baselines import FreeExpansionPrediction, TweezerPrediction, same_power_tweezer
from saddlectl.protocols.coherence import CoherencePropagation, protocol_coherence
from saddlectl.protocols.comparison import (
    NOISES,
    OpenLoopPrediction,
    admissible,
    best_release,
    channel_noise,
    coherence_figures,
    escape_probability,
    light_on_figures,
    release_times,
)
from saddlectl.protocols.gaussian import ExpansionObjective
from saddlectl.protocols.protocol import Protocol

MASS = 2.6e-17  # kg
W = 2 * math.pi * np.array([2e5, 2.3e5, 8e4])  # rad/s


def _thermal(n):
    n = np.asarray(n, float)
    return np.diag(np.r_[(2 * n + 1) * sc.hbar / (2 * MASS * W), (2 * n + 1) * sc.hbar * W / (2 * MASS)])


def _no_gas(separation_m):
    return np.zeros(np.shape(separation_m)[:-1])


@pytest.fixture(scope="module")
def quantum():
    model = load_model(MODELS / "quantum_uhv.yaml")
    return model, LinearGaussianModel(model)


def test_channel_noise_switches_each_channel(quantum):
    model, lgm = quantum
    assert channel_noise(lgm, gas=True, recoil=True) == (None, None)  # the model's own noise
    on, off = channel_noise(lgm, gas=True, recoil=False)
    np.testing.assert_array_equal(on, lgm.gas_noise)
    np.testing.assert_array_equal(off, lgm.gas_noise)
    on, off = channel_noise(lgm, gas=False, recoil=True)
    assert model.setup.forces.photon_recoil
    np.testing.assert_array_equal(on, velocity_noise(model.recoil_force_psd_two_sided, lgm.mass_kg))
    assert np.any(on != 0) and not np.any(off)  # no recoil once the light is off
    assert not any(np.any(q) for q in channel_noise(lgm, gas=False, recoil=False))
    # the two channels together are the model's noise (up to rounding of the sum)
    np.testing.assert_allclose(channel_noise(lgm, gas=True, recoil=False)[0]
                               + channel_noise(lgm, gas=False, recoil=True)[0], lgm.noise,
                               rtol=1e-12, atol=1e-15 * np.abs(lgm.noise).max())


def test_free_flight_figures_against_the_ballistic_closed_form():
    """No damping: Var x(T) = Var x(0) + Var v(0) T^2 and det of (x, v) stays, so without noise
    xi(T) = xi(0) sqrt(Var x(T) / Var x(0)); the gas (quadratic, localisation 1e26 /(m^2 s)) only
    lowers it, and free flight has no recoil channel."""
    p0, duration = _thermal([0.2, 0.3, 0.9]), 15e-6
    lam = 1e26
    gas_noise = velocity_noise(np.full(3, 2 * sc.hbar**2 * lam), MASS)
    free = FreeExpansionPrediction(p0, MASS, 0.0, gas_noise, _no_gas, duration, 0)
    fig = coherence_figures(free, np.linspace(0.0, duration, 5))
    assert set(fig.coherence_length_only_m) == set(NOISES)
    xi0 = fig.curves.coherence_length_m()[0, 0]
    ballistic = xi0 * math.sqrt(1 + p0[3, 3] / p0[0, 0] * duration**2)
    assert fig.coherence_length_only_m["none"] == pytest.approx(ballistic, rel=1e-8)
    assert fig.coherence_length_only_m["recoil"] == fig.coherence_length_only_m["none"]
    assert fig.coherence_length_only_m["gas"] == pytest.approx(fig.gaussian_coherence_length_m, rel=1e-12)
    assert fig.coherence_length_only_m["gas"] < 0.9 * ballistic  # the quadratic gas is felt
    # the exact function without decoherence is the noise-free Gaussian; the same without recoil
    assert fig.exact_gas_only is fig.exact
    assert fig.exact.coherence_length_m == pytest.approx(ballistic, rel=1e-6)
    assert fig.decoherence_factor == pytest.approx(1.0, rel=1e-6)
    assert fig.gaussian_decoherence_factor == pytest.approx(
        fig.coherence_length_only_m["gas"] / ballistic, rel=1e-12)


def test_tweezer_prediction_switches_its_force_noise():
    """Gas and recoil as Gaussian noises: each alone lowers xi, both lower it more; with a quadratic
    Gamma of the gas's localisation the exact function equals the Gaussian with gas and recoil."""
    from saddlectl.protocols.baselines import LoweredTweezer

    tweezer = LoweredTweezer.from_saddle_state(_thermal([0.2, 0.2, 0.7]), frequencies_rad_s=W,
                                               mass_kg=MASS, damping_rate_per_s=10.0,
                                               slew_limit_rad_s2=1e12, final_ratio=0.2)
    lam = np.full(3, 2e27)
    gas, recoil = 2 * sc.hbar**2 * lam, np.array([1e-40, 2e-40, 5e-40])
    prediction = TweezerPrediction(tweezer, gas, recoil, lambda d: quadratic_decoherence_function(
        d, localization_per_m2_s=lam), 15e-6, 0)
    fig = coherence_figures(prediction, [0.0, 7.5e-6, 15e-6])
    only = fig.coherence_length_only_m
    assert fig.gaussian_coherence_length_m < min(only["gas"], only["recoil"])
    assert max(only["gas"], only["recoil"]) < only["none"]
    assert fig.exact.coherence_length_m == pytest.approx(fig.gaussian_coherence_length_m, rel=1e-4)
    assert fig.exact_gas_only.coherence_length_m > fig.exact.coherence_length_m  # recoil left out


def test_same_power_tweezer_follows_the_model(quantum):
    model, _ = quantum
    p0 = _thermal([0.2, 0.2, 0.7])
    prediction = same_power_tweezer(model, p0, slew_limit_rad_s2=1e12, final_ratio=0.2,
                                    decoherence=_no_gas, duration_s=10e-6, axis=1)
    np.testing.assert_array_equal(prediction.tweezer.frequencies_rad_s,
                                  model.gaussian_tweezer_frequencies_rad_s)
    np.testing.assert_array_equal(prediction.recoil_psd_N2_s, model.tweezer().recoil_force_psd_two_sided)
    np.testing.assert_array_equal(prediction.gas_psd_N2_s, model.gas_force_psd_two_sided)
    assert prediction.tweezer.final_ratio == 0.2 and prediction.axis == 1


def test_open_loop_prediction_and_the_light_on(quantum):
    model, lgm = quantum
    oc = model.omega_c_closed_form()
    released = Protocol.switching([1.5 * oc, 0.0], [2e-6, 6e-6], 1e12, omega_max_rad_s=2 * oc,
                                  light_off_s=5e-6, label="stop, light off at 5 us")
    p0 = _thermal([0.3, 0.3, 0.9])
    prediction = OpenLoopPrediction(lgm, released, p0, released.duration_s, 0)
    times = np.linspace(0.0, released.duration_s, 4)
    direct = protocol_coherence(lgm, released, times, p0)
    np.testing.assert_array_equal(prediction.curves(times).covariances, direct.covariances)
    lit = prediction.light_on()
    assert lit.protocol.light_off_s is None and lit.protocol.label == "stop, light on"
    assert prediction.protocol.light_off_s == 5e-6  # unchanged
    gain, purity = light_on_figures(prediction)
    on = protocol_coherence(lgm, dataclasses.replace(released, light_off_s=None),
                            [0.0, released.duration_s], p0)
    assert gain == pytest.approx(on.coherence_length_m()[-1, 0] / on.coherence_length_m()[0, 0], rel=1e-12)
    assert purity == pytest.approx(on.purity()[-1], rel=1e-12)
    # the recoil stops with the light: the release keeps more purity than the light on to T
    assert prediction.curves([0.0, released.duration_s]).purity()[-1] > purity


def test_escape_and_admissibility_at_the_end():
    """A state far inside the radius does not escape; one of 10 radii does; the purity floor counts."""
    compact, wide = _thermal([0.2, 0.2, 0.2]), _thermal([0.2, 0.2, 0.2]) * 1e12
    wide[1, 1] = wide[0, 0]  # isotropic across: P(|r| > R) = exp(-R^2 / (2 s^2))
    curves = CoherencePropagation.from_covariances([0.0, 1e-6], np.stack([compact, wide]), mass_kg=MASS)
    radius = 10 * math.sqrt(wide[0, 0])
    expected = math.exp(-radius**2 / (2 * wide[0, 0]))
    assert escape_probability(curves, radius) == pytest.approx(expected, rel=1e-9)
    objective = ExpansionObjective(escape_probability_max=0.01, purity_floor=0.0)
    assert admissible(curves, objective, radius)
    assert not admissible(curves, objective, 2 * math.sqrt(wide[0, 0]))  # exp(-2) escapes
    floor = dataclasses.replace(objective, purity_floor=min(1.0, 2 * float(curves.purity()[-1])))
    assert not admissible(curves, floor, radius)


def test_release_times_and_the_best_release():
    assert release_times(2e-6, 10e-6, 5, release=False) == [None]
    offs = release_times(2e-6, 10e-6, 5, release=True)
    assert offs[0] is None and offs[1:] == pytest.approx([2e-6, 4e-6, 6e-6, 8e-6], rel=1e-15)
    # the largest admissible xi wins; an inadmissible larger one does not
    searches = [[(1.0, True), (5.0, False)], [(2.0, True), (3.0, True)], [(3.0, True)]]
    assert best_release(searches) == (1, 1, 3.0)  # the tie with search 2 keeps the first
    # none admissible: the first candidate, at -inf
    assert best_release([[(4.0, False)], [(9.0, False)]]) == (0, 0, -math.inf)
