"""Recoil in the focus: the local phase gradient against the Gouy closed form and the plane wave."""

import math

import numpy as np
import pytest

from saddlectl import load_model
from saddlectl.physics import noise
from saddlectl.physics.field import BeamSpec, ModeSpec
from saddlectl.physics.focusing import local_wavevector_per_m

MODELS = __import__("pathlib").Path(__file__).resolve().parents[2] / "models"


def _gaussian(waist_m):
    return BeamSpec(modes=(ModeSpec(0, 0, 1.0),), waist_m=waist_m, wavelength_m=1550e-9, power_W=0.1)


@pytest.mark.parametrize("z_over_zr", [-0.7, 0.0, 0.25, 1.3])
def test_axial_wavevector_is_the_gouy_closed_form(z_over_zr):
    """On the axis of LG00: k_z = k - 1 / (z_R (1 + zeta^2)), transverse components zero."""
    beam = _gaussian(0.8e-6)
    zr, k = beam.rayleigh_range_m, beam.wavenumber_per_m
    kl = local_wavevector_per_m(beam, (0.0, 0.0, z_over_zr * zr))
    assert kl[2] == pytest.approx(k - 1 / (zr * (1 + z_over_zr**2)), rel=1e-7)
    np.testing.assert_allclose(kl[:2], 0.0, atol=1e-9 * k)


@pytest.mark.parametrize("waist_m", [20e-6, 200e-6])
def test_plane_wave_limit(waist_m):
    """A wide focus (k z_R >> 1): the plane-wave weights (1/5, 2/5, 7/5) come back, the axial one
    short by 2 / (k z_R) (the Gouy slope at the focus)."""
    beam = _gaussian(waist_m)
    kl = local_wavevector_per_m(beam, (0.0, 0.0, 0.0))
    weights = noise.recoil_axis_weights("x", absorbed_wavevector_ratio=kl / beam.wavenumber_per_m)
    kzr = beam.wavenumber_per_m * beam.rayleigh_range_m
    assert weights[:2] == pytest.approx((0.2, 0.4), rel=1e-12)
    assert 1.4 - weights[2] == pytest.approx(2 / kzr, rel=1e-3)


def test_saddle_axial_recoil_at_z_eq():
    """Table I at z_eq: only LG00 is non-zero on the axis, so the Gouy slope sets the axial weight
    (0.4 + (k_z/k)^2 ~ 1.09 instead of 1.4); the transverse weights stay."""
    model = load_model(MODELS / "paper_table1.yaml")
    beam, z = model.beam, model.z_eq_m
    k, zr = beam.wavenumber_per_m, beam.rayleigh_range_m
    kz = k - 1 / (zr * (1 + (z / zr) ** 2))
    kl = local_wavevector_per_m(beam, model.equilibrium_state[:3])
    assert kl[2] == pytest.approx(kz, rel=1e-7)
    psd = model.recoil_force_psd_two_sided
    assert psd[2] / psd[0] == pytest.approx((0.4 + (kz / k) ** 2) / 0.2, rel=1e-6)
    assert psd[1] / psd[0] == pytest.approx(2.0, rel=1e-12)


def test_vectorial_focus_matches_the_debye_integral():
    """x-polarised LG00 behind NA 0.6 (f0 = 1): k_z at the focus is k <cos th> over the on-axis
    Debye integrand of E_x (sqrt(cos th) sin th (1 + cos th) / 2 exp(-sin^2 th / (f0 NA)^2)),
    a quadrature independent of the plane-wave sum."""
    from scipy import integrate

    from saddlectl.physics.focusing import FocusedBeam
    from saddlectl.physics.vectorial_field import Lens, plane_waves

    na, f0 = 0.6, 1.0
    paraxial = _gaussian(1e-6)
    lens = Lens(numerical_aperture=na, filling_factor=f0)
    beam = FocusedBeam(modes=paraxial.modes, waist_m=1e-6, wavelength_m=paraxial.wavelength_m,
                       power_W=paraxial.power_W, lens=lens, waves=plane_waves(paraxial, lens))

    def integrand(t, power):
        c = math.cos(t)
        return math.sqrt(c) * math.sin(t) * (1 + c) / 2 * math.exp(-(math.sin(t) / (f0 * na)) ** 2) * c**power

    top = math.asin(na)
    mean_cos = (integrate.quad(integrand, 0, top, args=(1,))[0]
                / integrate.quad(integrand, 0, top, args=(0,))[0])
    kl = local_wavevector_per_m(beam, (0.0, 0.0, 0.0))
    assert kl[2] == pytest.approx(beam.wavenumber_per_m * mean_cos, rel=1e-8)
