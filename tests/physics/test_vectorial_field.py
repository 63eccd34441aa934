"""The vectorial (Richards–Wolf) focus as plane waves: limits, closed forms, Maxwell, backends."""

import math

import casadi as ca
import numpy as np
import pytest
from scipy import integrate, special

from saddlectl.errors import ConfigError
from saddlectl.physics import field
from saddlectl.physics.field import NUMPY, BeamSpec, ModeSpec
from saddlectl.physics.vectorial_field import (
    IMPEDANCE_OHM,
    Lens,
    electric_field,
    fields,
    focal_plane_power,
    intensity,
    intensity_W_m2,
    plane_waves,
    poynting,
)

WAVELENGTH = 1550e-9
K = 2 * math.pi / WAVELENGTH
SADDLE = (ModeSpec(0, 0, 1.0), ModeSpec(0, 2, 0.75), ModeSpec(0, -2, 0.75))


def _beam(modes=SADDLE, waist_m=1e-6, power_W=0.5):
    return BeamSpec(modes=modes, waist_m=waist_m, wavelength_m=WAVELENGTH, power_W=power_W)


def _complex(pairs):
    return np.array([re + 1j * im for re, im in pairs])


def _ball(n, radius_m, seed):
    """n random points in a ball of radius ``radius_m`` [m] about the focus, shape (3, n)."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(3, n))
    return d / np.linalg.norm(d, axis=0) * radius_m * rng.uniform(0, 1, n) ** (1 / 3)


# ------------------------------------------------------------------ 1. paraxial limit
def _paraxial_deviation(modes, na, seed=0):
    """max |I_vectorial - I_paraxial| / max I_paraxial within 1.5 w0 and one Rayleigh range."""
    lens = Lens(numerical_aperture=na, filling_factor=1.0, aperture=False)
    beam = _beam(modes, waist_m=lens.paraxial_waist_m(WAVELENGTH))
    waves = plane_waves(beam, lens)
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(-1.5, 1.5, (2, 300)) * beam.waist_m
    z = rng.uniform(-1, 1, 300) * beam.rayleigh_range_m
    vectorial = intensity_W_m2(x, y, z, 0.3, waves, NUMPY)
    paraxial = field.intensity(beam, x, y, z, 0.3, NUMPY)
    return np.max(np.abs(vectorial - paraxial)) / np.max(paraxial)


def test_paraxial_limit_of_the_saddle_converges_as_na_squared():
    """Non-paraxial corrections are O(1 / (k w0)^2) = O(NA^2): fitted exponent 2 +- 0.2.

    f0 = 1 and no aperture: the pupil Gaussian at sin th = 1 is exp(-1 / (f0 NA)^2) <= e^-25,
    so the focus is the paraxial beam of waist w0 = lambda / (pi NA f0) plus O(NA^2).
    """
    nas = np.array([0.05, 0.1, 0.2])
    deviation = np.array([_paraxial_deviation(SADDLE, na) for na in nas])
    slope = np.polyfit(np.log(nas), np.log(deviation), 1)[0]
    assert abs(slope - 2) < 0.2, (slope, deviation)
    assert deviation[0] < 1.0 * nas[0] ** 2  # about 0.55 NA^2: a wrong mode phase would be O(1)


def test_paraxial_limit_keeps_the_phases_of_radial_and_odd_modes():
    """p > 0 and odd l: the pupil Gouy factor (-i)^(2p+|l|) makes the focus the paraxial beam.

    A wrong sign of i^(2p+|l|) or of the image inversion would change the interference pattern at
    O(1); the deviation found is about 2.5 NA^2.
    """
    modes = (ModeSpec(1, 0, 1.0), ModeSpec(0, 1, 0.5j), ModeSpec(1, -3, 0.4), ModeSpec(2, 2, -0.3))
    assert _paraxial_deviation(modes, 0.05) < 5 * 0.05**2


def test_paraxial_waist_follows_the_filling_factor():
    lens = Lens(numerical_aperture=0.6, filling_factor=0.8)
    assert lens.paraxial_waist_m(WAVELENGTH) == pytest.approx(WAVELENGTH / (math.pi * 0.6 * 0.8), rel=1e-15)


# ------------------------------------------------------------------ 2. Richards–Wolf integrals
def _richards_wolf_gaussian(rho, phi, z, na, f0, power_W):
    """Novotny–Hecht eqs. 3.66–3.68 for an x-polarised Gaussian pupil, scipy quad.

    E = (k f / 2) E0 [I00 + I02 cos 2phi, I02 sin 2phi, -2 i I01 cos phi] (our global phase: the
    factor i exp(-i k f) dropped), E0 = sqrt(2 Z0 P / T) sqrt(2 / pi) / w_p the pupil amplitude
    for P [W] at the focus, T = 1 - exp(-2 / f0^2).
    """
    theta_max = math.asin(na)

    def integral(weight, order):
        def part(theta, take):
            s, c = math.sin(theta), math.cos(theta)
            value = (math.exp(-(s**2) / (f0 * na) ** 2) * math.sqrt(c) * weight(s, c)
                     * special.jv(order, K * rho * s) * np.exp(1j * K * z * c))
            return take(value)

        options = {"epsabs": 1e-14, "epsrel": 1e-12, "limit": 200}  # the I_nm are O(0.1 - 1)
        re = integrate.quad(part, 0, theta_max, args=(np.real,), **options)[0]
        im = integrate.quad(part, 0, theta_max, args=(np.imag,), **options)[0]
        return re + 1j * im

    i00 = integral(lambda s, c: s * (1 + c), 0)
    i01 = integral(lambda s, c: s**2, 1)
    i02 = integral(lambda s, c: s * (1 - c), 2)
    transmission = 1 - math.exp(-2 / f0**2)
    prefactor = K / 2 * math.sqrt(2 * IMPEDANCE_OHM * power_W / transmission) * math.sqrt(2 / math.pi) / (
        f0 * na)
    return prefactor * np.array([i00 + i02 * math.cos(2 * phi), i02 * math.sin(2 * phi),
                                 -2j * i01 * math.cos(phi)])


@pytest.mark.parametrize(("na", "f0"), [(0.6, 1.0), (0.9, 1.0), (0.9, 0.7)])
def test_x_polarized_gaussian_matches_richards_wolf_integrals(na, f0):
    """E at points in the focal plane, on the axis and off both, within 3 wavelengths of the focus.

    Both sides are accurate to ~1e-13 of |E(0)| (quad to 1e-12 relative; the plane-wave quadrature's
    convergence); the agreement found is 5e-15, the test allows 1e-11.
    """
    beam = _beam((ModeSpec(0, 0, 1.0),), power_W=0.3)
    waves = plane_waves(beam, Lens(numerical_aperture=na, filling_factor=f0))
    points = [(0.0, 0.0, 0.0), (0.3, 0.4, 0.0), (0.7, 1.1, 0.0), (1.6, 2.5, 0.0), (0.0, 0.0, 0.5),
              (0.0, 0.0, -1.2), (0.5, -0.8, 0.9), (1.2, 2.9, -2.0)]  # (rho / lambda, phi, z / lambda)
    reference = np.array([_richards_wolf_gaussian(r * WAVELENGTH, phi, z * WAVELENGTH, na, f0, 0.3)
                          for r, phi, z in points])
    rho, phi, z = (np.array(v) for v in zip(*points, strict=True))
    x, y = rho * np.cos(phi) * WAVELENGTH, rho * np.sin(phi) * WAVELENGTH
    e = _complex(electric_field(x, y, z * WAVELENGTH, 0.0, waves, NUMPY)).T
    scale = np.abs(reference[0]).max()
    np.testing.assert_allclose(e / scale, reference / scale, rtol=0, atol=1e-11)


# ------------------------------------------------------------------ 3. power through the focal plane
def _encircled_power(waves, radius_m, n_r):
    """Integral of S_z over the focal-plane disk of radius ``radius_m`` [m] (GL in r, trapezoid in phi).

    S_z has azimuthal harmonics up to 2 (max|l| + 2) = 8, which 24 points integrate exactly.
    """
    x, w = np.polynomial.legendre.leggauss(n_r)
    r, wr = radius_m * (x + 1) / 2, radius_m / 2 * w
    phi = 2 * np.pi * np.arange(24) / 24
    rr, pp = np.meshgrid(r, phi, indexing="ij")
    s_z = poynting(rr * np.cos(pp), rr * np.sin(pp), 0 * rr, 0.4, waves, NUMPY)[2]
    return np.sum(s_z * rr * wr[:, None]) * 2 * np.pi / 24


@pytest.mark.parametrize("polarization", ["x", "circular"])
def test_focal_plane_flux_is_the_power(polarization):
    """Saddle at NA 0.6, f0 = 0.6, aperture on: integral of S_z over the focal plane = 0.5 W.

    The hard aperture edge gives the focal plane an Airy tail S_z ~ 1/r^3, so the power inside
    radius R is P - a/R + b/R^2 + O(1/R^3) once R is taken at the same phase of the ring pattern
    (multiples of the ring period lambda / (2 NA)); three radii (6, 12, 18 periods) extrapolate
    to R -> infinity with a residual of about 1e-5 (the raw deficit at 18 periods is 2e-3). The
    quadrature (64 x 96) resolves the field out to 15 wavelengths.
    """
    power = 0.5
    lens = Lens(numerical_aperture=0.6, filling_factor=0.6, polarization=polarization, n_theta=64, n_phi=96)
    waves = plane_waves(_beam(power_W=power), lens)
    radii = np.array([6, 12, 18]) * WAVELENGTH / (2 * 0.6)
    inside = np.array([_encircled_power(waves, r, int(12 * r / WAVELENGTH) + 20) for r in radii])
    assert np.all(np.diff(inside) > 0) and inside[-1] < power
    extrapolated = np.linalg.solve(np.stack([np.ones(3), 1 / radii, 1 / radii**2], axis=1), inside)[0]
    assert extrapolated == pytest.approx(power, rel=1e-4)
    # Parseval's identity of the angular spectrum, for any saddle angle
    assert focal_plane_power(waves, theta_rad=1.1) == pytest.approx(power, rel=1e-13)


# ------------------------------------------------------------------ 4. Maxwell's equations
def test_fields_are_transverse_and_satisfy_faraday_and_ampere():
    """div E = div H = 0, curl E = i omega mu0 H, curl H = -i omega eps0 E (CasADi AD).

    Exact per plane wave, so the residuals are rounding: 1e-12 of k |E| (and k |H|).
    """
    waves = plane_waves(_beam(), Lens(numerical_aperture=0.8, filling_factor=0.9, polarization=0.4))
    r = ca.SX.sym("r", 3)
    e, h = fields(r[0], r[1], r[2], 0.25, waves, ca)
    flat = ca.vertcat(*[v for pair in (*e, *h) for v in pair])
    f = ca.Function("f", [r], [flat, ca.jacobian(flat, r)])
    for point in _ball(6, 2 * WAVELENGTH, seed=3).T:
        value, jac = (np.asarray(v) for v in f(point))
        value = value.ravel()
        ev, hv = value[0:6:2] + 1j * value[1:6:2], value[6:12:2] + 1j * value[7:12:2]
        de = jac[0:6:2] + 1j * jac[1:6:2]  # de[i, j] = dE_i / dx_j
        dh = jac[6:12:2] + 1j * jac[7:12:2]
        scale_e, scale_h = K * np.linalg.norm(ev), K * np.linalg.norm(hv)
        assert abs(np.trace(de)) < 1e-12 * scale_e
        assert abs(np.trace(dh)) < 1e-12 * scale_h

        def curl(d):
            return np.array([d[2, 1] - d[1, 2], d[0, 2] - d[2, 0], d[1, 0] - d[0, 1]])

        np.testing.assert_allclose(curl(de), 1j * K * IMPEDANCE_OHM * hv, rtol=0, atol=1e-12 * scale_e)
        np.testing.assert_allclose(curl(dh), -1j * K / IMPEDANCE_OHM * ev, rtol=0, atol=1e-12 * scale_h)


# ------------------------------------------------------------------ 5. transmission
def _lg0l_inside(l, u):
    """Fraction of |LG_{0,l}|^2 power inside radius R, u = R^2 / w_p^2, l = 0 or 2 (closed forms)."""
    v = 2 * u
    if l == 0:
        return 1 - math.exp(-v)
    return 1 - math.exp(-v) * (1 + v + v**2 / 2)


@pytest.mark.parametrize("f0", [1.0, 0.6])
def test_aperture_transmission_matches_closed_forms(f0):
    """rho < f NA with w_p = f0 f NA: u = 1 / f0^2. At f0 = 1: LG00 86.5 %, LG0,+-2 32.3 %."""
    lens = Lens(numerical_aperture=0.6, filling_factor=f0)
    for l in (0, 2, -2):
        waves = plane_waves(_beam((ModeSpec(0, l, 1.0),)), lens)
        assert waves.transmission == pytest.approx(_lg0l_inside(abs(l), 1 / f0**2), rel=1e-12)
    saddle = plane_waves(_beam(), lens).transmission
    expected = (_lg0l_inside(0, 1 / f0**2) + 2 * 0.75**2 * _lg0l_inside(2, 1 / f0**2)) / (1 + 2 * 0.75**2)
    assert saddle == pytest.approx(expected, rel=1e-12)
    if f0 == 1.0:
        assert round(_lg0l_inside(0, 1.0), 3) == 0.865 and round(_lg0l_inside(2, 1.0), 3) == 0.323


def test_unclipped_lens_still_stops_at_sin_theta_one():
    """aperture=False: the pupil ends at rho = f, u = 1 / (f0 NA)^2 (LG00 at f0 = 1: 99.6 %)."""
    lens = Lens(numerical_aperture=0.6, filling_factor=1.0, aperture=False)
    waves = plane_waves(_beam((ModeSpec(0, 0, 1.0),)), lens)
    assert waves.transmission == pytest.approx(_lg0l_inside(0, 1 / 0.6**2), rel=1e-12)
    small = Lens(numerical_aperture=0.3, filling_factor=0.5, aperture=False)
    assert plane_waves(_beam(), small).transmission == pytest.approx(1.0, abs=1e-13)


# ------------------------------------------------------------------ 6. rotation by the saddle angle
def _rotation_mismatch(polarization, theta_rad):
    waves = plane_waves(_beam(), Lens(numerical_aperture=0.6, filling_factor=0.6, polarization=polarization))
    x, y, z = _ball(400, 2 * WAVELENGTH, seed=5)
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    rotated = intensity(c * x - s * y, s * x + c * y, z, theta_rad, waves, NUMPY)
    peak = intensity(0, 0, 0, 0, waves, NUMPY)
    return np.max(np.abs(rotated - intensity(x, y, z, 0.0, waves, NUMPY))) / peak


def test_circular_polarization_rotates_rigidly():
    """I(R(theta) r, theta) = I(r, 0): the exp(-i l theta) phases and the spin phase e^{-i theta} agree."""
    for theta in (0.7, 2.0):
        assert _rotation_mismatch("circular", theta) < 1e-12


def test_linear_polarization_does_not_rotate_rigidly():
    """The polarisation stays along x while the LG pattern turns: a 7 % change of |E|^2 (of I(0))."""
    mismatch = _rotation_mismatch("x", 0.7)
    assert 0.03 < mismatch < 0.15


# ------------------------------------------------------------------ 7. backends
def test_casadi_intensity_and_its_hessian_at_the_focus():
    """SX graph = numpy to 1e-12; Hessian = 4th-order finite differences of numpy.

    With h = lambda / 200 the difference formula's truncation error is ~(k h)^4 ~ 1e-8 and its
    rounding ~1e-16 / (k h)^2 ~ 1e-13 of the largest curvature; the test allows 1e-6.
    """
    waves = plane_waves(_beam(), Lens(numerical_aperture=0.6, filling_factor=0.6))
    r, theta = ca.SX.sym("r", 3), ca.SX.sym("theta")
    expr = intensity(r[0], r[1], r[2], theta, waves, ca)
    f = ca.Function("intensity", [r, theta], [expr, ca.hessian(expr, r)[0]])
    x, y, z = _ball(5, 2 * WAVELENGTH, seed=7)
    peak = intensity(0, 0, 0, 0, waves, NUMPY)
    for point in zip(x, y, z, strict=True):
        value = float(f(point, 0.9)[0])
        assert value == pytest.approx(float(intensity(*point, 0.9, waves, NUMPY)), abs=1e-12 * peak)
    hessian = np.asarray(f([0, 0, 0], 0.0)[1])
    h = WAVELENGTH / 200
    steps = np.eye(3) * h

    def value(v):
        return float(intensity(v[0], v[1], v[2], 0.0, waves, NUMPY))

    def second(i, j):
        c = (-1 / 12, 2 / 3, -2 / 3, 1 / 12)
        offsets = (-2, -1, 1, 2)
        return sum(ci * cj * value(a * steps[i] + b * steps[j])
                   for ci, a in zip(c, offsets, strict=True) for cj, b in zip(c, offsets, strict=True)) / h**2

    numeric = np.array([[second(i, j) for j in range(3)] for i in range(3)])
    scale = np.abs(hessian).max()
    np.testing.assert_allclose(hessian, numeric, rtol=0, atol=1e-6 * scale)
    assert abs(hessian[0, 1]) < 1e-12 * scale  # x -> -x, y -> -y symmetry (n_phi a multiple of 4)
    assert hessian[0, 0] > 0 > hessian[1, 1] and hessian[2, 2] < 0  # the saddle: anti-trapping along x


def test_any_backend_with_cos_and_sin_gives_the_numpy_field():
    """The one-term-per-wave path (here ``math`` with floats) equals the vectorised numpy path."""
    waves = plane_waves(_beam(), Lens(numerical_aperture=0.7, filling_factor=0.8, polarization="circular",
                                      n_theta=8, n_phi=12))
    point = (0.3 * WAVELENGTH, -0.2 * WAVELENGTH, 0.4 * WAVELENGTH)
    e_math, h_math = fields(*point, 0.6, waves, math)
    e_np, h_np = fields(*point, 0.6, waves, NUMPY)
    np.testing.assert_allclose(_complex(e_math), _complex(e_np), rtol=1e-13)
    np.testing.assert_allclose(_complex(h_math), _complex(h_np), rtol=1e-13)


def test_numpy_arrays_broadcast_and_keep_their_shape():
    waves = plane_waves(_beam(), Lens(numerical_aperture=0.6, filling_factor=0.6, n_theta=10, n_phi=12))
    x = np.linspace(-1, 1, 6).reshape(2, 3) * WAVELENGTH
    value = intensity(x, 0.0, 0.2 * WAVELENGTH, np.array([0.0, 0.5, 1.0]), waves, NUMPY)
    assert value.shape == (2, 3)
    assert value[1, 2] == pytest.approx(float(intensity(x[1, 2], 0.0, 0.2 * WAVELENGTH, 1.0, waves, NUMPY)),
                                        rel=1e-14)


# ------------------------------------------------------------------ input checks
@pytest.mark.parametrize(("kwargs", "match"), [
    ({"numerical_aperture": 1.2, "filling_factor": 1.0}, "numerical_aperture"),
    ({"numerical_aperture": 0.6, "filling_factor": 0.0}, "filling_factor"),
    ({"numerical_aperture": 0.6, "filling_factor": 1.0, "polarization": "radial"}, "polarization"),
    ({"numerical_aperture": 0.6, "filling_factor": 1.0, "n_phi": 1}, "n_phi"),
])
def test_bad_lens_is_refused(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        Lens(**kwargs)
