"""The lens window: the axial equilibrium against an independent on-axis Debye integral, the limits."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.constants as sc
from scipy import integrate, optimize

from saddlectl import load_model
from saddlectl.physics import lens_window as lw
from saddlectl.physics.field import beam_spec
from saddlectl.physics.focusing import lens_of
from saddlectl.physics.vectorial_field import plane_waves

MODELS = Path(__file__).resolve().parents[2] / "models"


@pytest.fixture(scope="module")
def table1():
    """The Table I setup (paraxial model: only its numbers are used) and its lens."""
    model = load_model(MODELS / "paper_table1.yaml")
    return model, beam_spec(model.setup), lens_of(model.setup)


def _debye_axial_force(beam, na, f0, re_alpha, sigma_ext, z):
    """F_z(0, 0, z) [N] up to a positive factor, from the on-axis Debye integrals of E and H.

    x-polarised pupil of LG_0l modes (l = 0, +-2) behind an aplanatic lens clipped at NA. On the
    axis the azimuthal integral leaves E_x ~ A_0 (1 + c)/2 + (A_2 + A_-2)(c - 1)/4,
    E_y ~ i (A_2 - A_-2)(c - 1)/4, Z0 H_y ~ A_0 (1 + c)/2 + (A_2 + A_-2)(1 - c)/4,
    Z0 H_x ~ -i (A_2 - A_-2)(1 - c)/4 (c = cos th), with A_l = a_l (-i)^|l| LG_0l(pupil) e^{-i l theta_s};
    only LG00 survives in the paraxial limit c -> 1. Averaged over 8 saddle angles."""
    k = 2 * math.pi / beam.wavelength_m
    amps = {m.l: complex(m.amplitude) for m in beam.modes}
    top = math.asin(na)

    def profile(l, t):
        s = math.sin(t) / (f0 * na)
        norm = math.sqrt(2 / (math.pi * math.factorial(abs(l))))
        return norm * (math.sqrt(2) * s) ** abs(l) * math.exp(-s * s)

    def field(theta_s, zz, derivative=False):
        def part(fun):
            def f(t):
                c = math.cos(t)
                a = {l: amps.get(l, 0) * (-1j) ** abs(l) * profile(l, t) * np.exp(-1j * l * theta_s)
                     for l in (0, 2, -2)}
                value = fun(a, c) * math.sqrt(c) * math.sin(t) * np.exp(1j * k * zz * c)
                return value * (1j * k * c if derivative else 1)
            re = integrate.quad(lambda t: f(t).real, 0, top, epsabs=0, epsrel=1e-11, limit=200)[0]
            im = integrate.quad(lambda t: f(t).imag, 0, top, epsabs=0, epsrel=1e-11, limit=200)[0]
            return re + 1j * im
        ex = part(lambda a, c: a[0] * (1 + c) / 2 + (a[2] + a[-2]) * (c - 1) / 4)
        ey = part(lambda a, c: 1j * (a[2] - a[-2]) * (c - 1) / 4)
        hx = part(lambda a, c: -1j * (a[2] - a[-2]) * (1 - c) / 4)
        hy = part(lambda a, c: a[0] * (1 + c) / 2 + (a[2] + a[-2]) * (1 - c) / 4)
        return np.array([ex, ey]), np.array([hx, hy])

    z0 = 1 / (sc.epsilon_0 * sc.c)
    total = 0.0
    for theta_s in np.pi * np.arange(8) / 8:
        e, h = field(theta_s, z)
        de, _ = field(theta_s, z, derivative=True)
        d_intensity = np.real(np.vdot(e, de)) / z0
        s_z = 0.5 * np.real(e[0] * np.conj(h[1] / z0) - e[1] * np.conj(h[0] / z0))
        total += re_alpha / (2 * sc.c * sc.epsilon_0) * d_intensity + sigma_ext / sc.c * s_z
    return total / 8


def test_axial_equilibrium_matches_the_debye_integral(table1):
    """Behind NA 0.6 at f0 = 0.7 (inside the window): z_eq of the plane-wave sum is the root of the
    on-axis Debye force (both with the scattering force), to the quadrature's accuracy."""
    model, beam, lens = table1
    lens = dataclasses.replace(lens, filling_factor=0.7)
    z_eq = lw.axial_equilibrium_m(plane_waves(beam, lens), lens, re_alpha=model.alpha.real,
                                  sigma_ext_m2=model.sigma_ext_m2)
    assert z_eq > 1e-6  # pushed well beyond the focus
    root = optimize.brentq(lambda z: _debye_axial_force(beam, 0.6, 0.7, model.alpha.real,
                                                        model.sigma_ext_m2, z),
                           0.8 * z_eq, 1.2 * z_eq, xtol=1e-13)
    assert z_eq == pytest.approx(root, rel=1e-6)


def test_window_behind_na_06(table1):
    """The saddle needs f0 below ~0.77, the axial equilibrium f0 above ~0.61: a window, not a trap;
    and the limits are where the criteria change (just inside and outside each)."""
    model, beam, lens = table1
    kw = {"re_alpha": model.alpha.real, "sigma_ext_m2": model.sigma_ext_m2}
    window = lw.lens_window(beam, lens, tol=1e-3, **kw)
    assert window.has_window
    f_min, f_max = window.axial_equilibrium_filling_factor_min, window.saddle_filling_factor_max
    assert 0.5 < f_min < f_max < 0.9
    for f0, held in ((f_min * 0.99, False), (f_min * 1.01, True)):
        lens_f0 = dataclasses.replace(lens, filling_factor=f0)
        assert math.isfinite(lw.axial_equilibrium_m(plane_waves(beam, lens_f0), lens_f0, **kw)) is held
    for f0, saddle in ((f_max * 0.99, True), (f_max * 1.01, False)):
        curvature = lw.focal_curvature(plane_waves(beam, dataclasses.replace(lens, filling_factor=f0)))
        assert bool(curvature[0] > 0) is saddle


def test_no_scattering_no_lower_limit(table1):
    """The gradient force alone holds the particle at the focus at every filling factor."""
    model, beam, lens = table1
    assert lw.axial_equilibrium_filling_factor_min(beam, lens, re_alpha=model.alpha.real,
                                                   sigma_ext_m2=0.0) == lw.FILLING_FACTOR_RANGE[0]
