import math

import numpy as np
import pytest
from scipy import constants as sc

from saddlectl.physics import gas, noise, particle
from saddlectl.physics.field import (
    NUMPY,
    BeamSpec,
    ModeSpec,
    frequency_shift_for_rotation,
    intensity,
)

SADDLE = (ModeSpec(0, 0, 1.0), ModeSpec(0, 2, 0.75), ModeSpec(0, -2, 0.75))
W0 = 822e-9
LAMBDA = 1550e-9


def beam(modes=SADDLE, power=0.5):
    return BeamSpec(modes=modes, waist_m=W0, wavelength_m=LAMBDA, power_W=power)


@pytest.mark.parametrize("modes", [
    SADDLE,
    (ModeSpec(1, 1, 0.3 + 0.4j), ModeSpec(0, -3, 1.0), ModeSpec(2, 0, -0.5j)),
])
@pytest.mark.parametrize("z", [0.0, 0.9e-6, -4e-6])
def test_intensity_integrates_to_power(modes, z):
    b = beam(modes)
    zr = b.rayleigh_range_m
    half = 7 * W0 * math.sqrt(1 + (z / zr) ** 2)
    g = np.linspace(-half, half, 701)
    xx, yy = np.meshgrid(g, g)
    total = intensity(b, xx, yy, z, 0.37, NUMPY).sum() * (g[1] - g[0]) ** 2
    assert total == pytest.approx(0.5, rel=1e-9)


def test_saddle_intensity_matches_corrected_closed_form():
    # |E|^2 = 32 P/(17 c eps0 pi w^2) exp(-2r^2/w^2) [1 + 3 sqrt2 cos(2 chi)(x'^2-y'^2)/w^2
    #          + 9/2 (x'^2-y'^2)^2/w^4]  (the paper prints 16, 6 sqrt2 and 18 instead)
    b = beam()
    rng = np.random.default_rng(1)
    for x, y, z, th in rng.uniform([-2e-6, -2e-6, -3e-6, 0], [2e-6, 2e-6, 3e-6, 6.3], (20, 4)):
        zr = b.rayleigh_range_m
        w2 = W0**2 * (1 + (z / zr) ** 2)
        chi = math.atan(z / zr)
        xp = x * math.cos(th) + y * math.sin(th)
        yp = y * math.cos(th) - x * math.sin(th)
        d = xp**2 - yp**2
        e2 = (32 * 0.5 / (17 * sc.c * sc.epsilon_0 * math.pi * w2) * math.exp(-2 * (x * x + y * y) / w2)
              * (1 + 3 * math.sqrt(2) * math.cos(2 * chi) * d / w2 + 4.5 * d**2 / w2**2))
        assert intensity(b, x, y, z, th, NUMPY) == pytest.approx(sc.c * sc.epsilon_0 / 2 * e2,
                                                                  rel=1e-12)


def test_theta_rotates_the_pattern():
    b = beam((ModeSpec(0, 0, 1.0), ModeSpec(1, 2, 0.6 + 0.2j), ModeSpec(0, -1, 0.3)))
    rng = np.random.default_rng(2)
    for x, y, z, th in rng.uniform([-2e-6, -2e-6, -2e-6, 0], [2e-6, 2e-6, 2e-6, 6.3], (10, 4)):
        xp = x * math.cos(th) + y * math.sin(th)
        yp = -x * math.sin(th) + y * math.cos(th)
        assert intensity(b, x, y, z, th, NUMPY) == pytest.approx(
            intensity(b, xp, yp, z, 0.0, NUMPY), rel=1e-12)


def test_frequency_shifts_rotate_at_omega():
    omega = 2 * math.pi * 280e3
    modes = tuple(ModeSpec(m.p, m.l, m.amplitude, frequency_shift_for_rotation(m.l, omega))
                  for m in SADDLE)
    b = beam(modes)
    for t in (0.0, 0.3e-6, 1.7e-6):
        assert intensity(b, 0.4e-6, -0.2e-6, 0.1e-6, 0.0, NUMPY, time_s=t) == pytest.approx(
            intensity(b, 0.4e-6, -0.2e-6, 0.1e-6, omega * t, NUMPY), rel=1e-12)
    assert frequency_shift_for_rotation(2, omega) == pytest.approx(2 * 280e3)


def test_polarizability_limits():
    a, n = 150e-9, 1.4204
    alpha0 = particle.clausius_mossotti(a, n**2)
    assert alpha0 == pytest.approx(4 * math.pi * sc.epsilon_0 * a**3 * (n**2 - 1) / (n**2 + 2))
    # radiative correction vanishes for a tiny sphere
    tiny = 1e-9
    assert particle.polarizability(tiny, n, LAMBDA) == pytest.approx(
        particle.clausius_mossotti(tiny, n**2), rel=1e-5)
    # optical theorem for a lossless sphere: extinction = scattering
    alpha = particle.polarizability(a, n, LAMBDA)
    assert particle.extinction_cross_section(alpha, LAMBDA) == pytest.approx(
        particle.scattering_cross_section(alpha, LAMBDA), rel=1e-12)
    # absorption adds extinction
    lossy = particle.polarizability(a, n + 0.01j, LAMBDA)
    assert particle.extinction_cross_section(lossy, LAMBDA) > particle.scattering_cross_section(
        lossy, LAMBDA)


def test_gas_damping_limits():
    a, m, temp = 150e-9, 26e-18, 293.0
    mu = gas.viscosity("air", temp)
    assert mu == pytest.approx(1.81e-5, rel=5e-3)
    # continuum: Stokes drag
    assert gas.damping_rate("air", 1e9, temp, a, m) == pytest.approx(6 * math.pi * mu * a / m,
                                                                      rel=1e-3)
    # free molecular: proportional to pressure, gamma = 6 pi mu a 0.619 (1 + 0.31/1.152... ) / (m Kn)
    low = [gas.damping_rate("air", p, temp, a, m) for p in (1e-3, 1e-2)]
    assert low[1] / low[0] == pytest.approx(10.0, rel=1e-4)
    # Epstein limit with the Beresnev factor: gamma -> 6 pi mu a 0.619 / (m Kn)
    kn = gas.mean_free_path("air", 1e-3, temp) / a
    assert low[0] == pytest.approx(6 * math.pi * mu * a * 0.619 / (m * kn), rel=1e-5)


def test_noise_strengths():
    m, g, temp = 26e-18, 3e4, 293.0
    assert noise.thermal_force_psd(m, g, temp) == pytest.approx(2 * m * g * sc.k * temp)
    assert noise.thermal_velocity(m, temp) == pytest.approx(12.47e-3, rel=1e-3)  # 12.5 mm/s
    s = noise.recoil_force_psd(1e-9, LAMBDA, "x")
    k = 2 * math.pi / LAMBDA
    rate = 1e-9 / (sc.hbar * sc.c * k)
    assert s == pytest.approx(tuple(w * (sc.hbar * k) ** 2 * rate for w in (0.2, 0.4, 1.4)))
