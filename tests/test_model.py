"""The setup's noise strengths as TrapModel properties, and the same-power Gaussian tweezer.

Every strength is checked against its formula evaluated here from :mod:`saddlectl.physics.noise`
and the model's numbers (mass, damping, scattering cross-section, the intensity at the
equilibrium): the same floating-point operations, so the numbers are identical, not merely close.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import constants as sc
from testkit import MODELS

from saddlectl import load_model
from saddlectl.errors import ConfigError
from saddlectl.physics import noise
from saddlectl.physics.focusing import local_wavevector_per_m

NAMES = ("gas_force_psd", "recoil_force_psd", "force_psd", "imprecision_psd")


@pytest.fixture(scope="module")
def feedback():
    """Recoil on, x polarisation, a detection section."""
    return load_model(MODELS / "paper_feedback.yaml")


@pytest.fixture(scope="module")
def table1():
    """Recoil off, no detection section."""
    return load_model(MODELS / "paper_table1.yaml")


def _recoil_by_hand(model):
    intensity = float(model.symbolic.intensity(model.equilibrium_state[:3], 0.0))
    k_local = local_wavevector_per_m(model.beam, model.equilibrium_state[:3])
    return np.array(noise.recoil_force_psd(model.sigma_scat_m2 * intensity, model.beam.wavelength_m,
                                           model.setup.laser.polarization,
                                           absorbed_wavevector_per_m=k_local))


@pytest.mark.parametrize("name", NAMES)
def test_strengths_have_shape_three_are_read_only_and_one_sided_is_twice_two_sided(feedback, name):
    two = getattr(feedback, f"{name}_two_sided")
    one = getattr(feedback, f"{name}_one_sided")
    assert two.shape == one.shape == (3,)
    assert np.all(two > 0)
    np.testing.assert_array_equal(one, 2.0 * two)  # a factor 2 is exact in floating point
    assert getattr(feedback, f"{name}_two_sided") is two  # cached
    with pytest.raises(ValueError, match="read-only"):
        two[0] = 0.0


def test_gas_and_recoil_against_the_physics_formulas(feedback):
    thermal = noise.thermal_force_psd(feedback.mass_kg, feedback.damping_rate_per_s,
                                      feedback.temperature_K)
    assert thermal == 2 * feedback.mass_kg * feedback.damping_rate_per_s * sc.k * feedback.temperature_K
    np.testing.assert_array_equal(feedback.gas_force_psd_two_sided, [thermal] * 3)
    recoil = _recoil_by_hand(feedback)
    np.testing.assert_array_equal(feedback.recoil_force_psd_two_sided, recoil)
    # x polarisation: weights (1/5, 2/5, 2/5 + (k_z/k)^2) of (hbar k)^2 per scattered photon, k_z the
    # axial wavevector of the focus at the equilibrium (7/5 for a plane wave; issue 28)
    kz_ratio = local_wavevector_per_m(feedback.beam, feedback.equilibrium_state[:3])[2] / (
        feedback.beam.wavenumber_per_m)
    np.testing.assert_allclose(recoil / recoil[0], [1.0, 2.0, 5 * (0.4 + kz_ratio**2)], rtol=1e-12)


def test_force_psd_adds_the_recoil_only_when_the_setup_has_it(feedback, table1):
    assert feedback.setup.forces.photon_recoil and not table1.setup.forces.photon_recoil
    np.testing.assert_array_equal(feedback.force_psd_two_sided,
                                  feedback.gas_force_psd_two_sided + _recoil_by_hand(feedback))
    np.testing.assert_array_equal(table1.force_psd_two_sided, table1.gas_force_psd_two_sided)
    # the recoil strength exists with recoil off too (a comparison, not a force of the model)
    np.testing.assert_array_equal(table1.recoil_force_psd_two_sided, _recoil_by_hand(table1))


def test_imprecision_is_the_heisenberg_pair_of_the_recoil_over_the_efficiency(feedback):
    eta = np.array(feedback.setup.detection.efficiency.as_tuple())
    recoil = _recoil_by_hand(feedback)
    np.testing.assert_array_equal(feedback.imprecision_psd_two_sided, sc.hbar**2 / (4.0 * eta * recoil))
    # S_imp S_ba = hbar^2 / (4 eta) two-sided, hbar^2 / eta one-sided
    np.testing.assert_allclose(feedback.imprecision_psd_one_sided * feedback.recoil_force_psd_one_sided,
                               sc.hbar**2 / eta, rtol=1e-14)


@pytest.mark.parametrize("name", ["imprecision_psd_two_sided", "imprecision_psd_one_sided"])
def test_imprecision_without_a_detection_section_is_a_config_error(table1, name):
    assert table1.setup.detection is None
    with pytest.raises(ConfigError, match=r"^detection: the setup has no detection section"):
        getattr(table1, name)


def test_tweezer_is_the_same_setup_with_lg00_alone(feedback):
    tweezer = feedback.tweezer()
    assert tweezer is feedback.tweezer()
    assert [(m.p, m.l, m.amplitude) for m in tweezer.setup.beam.modes] == [(0, 0, 1.0)]
    assert tweezer.beam.power_W == feedback.beam.power_W
    assert tweezer.beam.waist_m == feedback.beam.waist_m
    assert tweezer.setup.gas == feedback.setup.gas and tweezer.mass_kg == feedback.mass_kg
    # on the axis only LG00 carries intensity: 1 / (1 + 2 * 0.75^2) of the saddle's normalised power
    np.testing.assert_allclose(feedback.recoil_force_psd_two_sided / tweezer.recoil_force_psd_two_sided,
                               1 / (1 + 2 * 0.75**2), rtol=1e-9)


def test_gaussian_tweezer_frequencies_are_the_tweezer_focal_curvatures(feedback):
    w = feedback.gaussian_tweezer_frequencies_rad_s
    assert w.shape == (3,) and not w.flags.writeable
    wx2, wy2, wz2 = feedback.tweezer().focal_stiffness()  # x' is "anti-trapping" by convention: sign
    np.testing.assert_allclose(w, np.sqrt([-wx2, wy2, wz2]), rtol=1e-12)
    assert w[0] == pytest.approx(w[1], rel=1e-12)  # a round focus
    assert 2 * math.pi * 10e3 < w[2] < w[0]
