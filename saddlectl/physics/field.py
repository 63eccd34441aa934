"""Paraxial field of a superposition of Laguerre–Gauss modes — the one field expression of saddlectl.

The expression is written once, for any "math backend" offering ``exp, sqrt, atan, cos, sin, pi``:
CasADi (``casadi`` module, symbolic, for forces by automatic differentiation), sympy (closed forms)
or numpy (plots). Complex numbers are carried as ``(real, imaginary)`` pairs so that the same code
runs on CasADi's real-valued SX graphs.

Conventions
-----------
* Time dependence ``exp(-i omega t)`` and propagation ``exp(+i k z)`` (physics convention); the paper
  prints the opposite sign convention for the curvature and Gouy phases, which leaves the intensity
  unchanged but flips the direction of the transverse energy flow.
* LG_{p,l}(r, phi, z) = C_pl / w (sqrt(2) r / w)^|l| L_p^|l|(2 r^2 / w^2) exp(-r^2 / w^2)
  exp(i k r^2 / (2 R)) exp(i l phi) exp(-i (2p + |l| + 1) arctan(z / z_R)),
  C_pl = sqrt(2 p! / (pi (p + |l|)!)), so that the integral of |LG|^2 over a transverse plane is 1.
  ``(r e^{i phi})^|l|`` is evaluated as ``(x +- i y)^|l|``, a polynomial, smooth on the axis.
* The saddle angle ``theta`` multiplies mode l by ``exp(-i l theta)``; this rotates the whole pattern
  by +theta about z (x' = x cos theta + y sin theta is the rotating coordinate).
* A mode shifted in optical frequency by delta [Hz] picks up ``exp(-2 pi i delta t)``; the pattern
  therefore rotates at Omega = 2 pi delta / l (see :func:`frequency_shift_for_rotation`).

Evaluation: the expression above is computed factored, U = V exp(i Phi). The factors common to
all modes -- sqrt(2/pi) / w exp(-r^2 / w^2) and the phase Phi = k r^2 / (2R) - arctan(z / z_R)
(:func:`common_factor`) -- are computed once; each mode contributes a polynomial in x, y times
its Gouy phase relative to the lowest order, written algebraically (:func:`mode_factor`), times
a coefficient that depends on theta (and time) only (:func:`mode_coefficients`). Intensity and
energy flow then need no trigonometric function of the position
(:func:`superposition_factored`); :func:`superposition` and :func:`lg_mode` return U itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

Complex = tuple  # (real, imaginary) pair of backend scalars

NUMPY = SimpleNamespace(exp=np.exp, sqrt=np.sqrt, atan=np.arctan, cos=np.cos, sin=np.sin, pi=np.pi)


@dataclass(frozen=True)
class ModeSpec:
    """One LG component: radial index p, azimuthal index l, complex amplitude, frequency shift [Hz]."""

    p: int
    l: int
    amplitude: complex
    frequency_shift_hz: float = 0.0


@dataclass(frozen=True)
class BeamSpec:
    """A normalised LG superposition focused to waist ``waist_m`` at wavelength ``wavelength_m``."""

    modes: tuple[ModeSpec, ...]
    waist_m: float
    wavelength_m: float
    power_W: float

    @property
    def rayleigh_range_m(self) -> float:
        """z_R = pi w0^2 / lambda [m]."""
        return math.pi * self.waist_m**2 / self.wavelength_m

    @property
    def wavenumber_per_m(self) -> float:
        """k = 2 pi / lambda [1/m]."""
        return 2.0 * math.pi / self.wavelength_m

    @property
    def norm(self) -> float:
        """Sum over distinct (p, l) of |sum of amplitudes|^2: the power of the unnormalised sum."""
        combined: dict[tuple[int, int], complex] = {}
        for mode in self.modes:
            combined[(mode.p, mode.l)] = combined.get((mode.p, mode.l), 0) + mode.amplitude
        return float(sum(abs(a) ** 2 for a in combined.values()))


def _cmul(a: Complex, b: Complex) -> Complex:
    return (a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0])


def _focal_factors(z, rayleigh_range_m, ops):
    """zeta = z / z_R, t = 1 / (1 + zeta^2) = w0^2 / w(z)^2 and g^2 = exp(-2 i arctan zeta).

    ``g^2 = (1 - i zeta)^2 t`` is the Gouy phase of one step of mode order, written without
    ``arctan``: exp(-i arctan zeta) = (1 - i zeta) sqrt(t).
    """
    zeta = z / rayleigh_range_m
    t = 1 / (1 + zeta**2)
    return zeta, t, ((1 - zeta**2) * t, -2 * zeta * t)


def common_factor(x, y, z, waist_m, rayleigh_range_m, wavenumber_per_m, ops):
    """The part of every LG mode that does not depend on (p, l): ``(amplitude, phase)``.

    ``amplitude = sqrt(2 / pi) / w(z) exp(-r^2 / w(z)^2)`` [1/m] (real) and
    ``phase = k r^2 / (2 R(z)) - arctan(z / z_R)`` [rad] (curvature and the Gouy phase of the
    lowest order); LG_{p,l} = amplitude exp(i phase) :func:`mode_factor`.
    """
    w0, zr, k = waist_m, rayleigh_range_m, wavenumber_per_m
    zeta, t, _ = _focal_factors(z, zr, ops)
    r2 = x**2 + y**2
    amplitude = ops.sqrt(2 * t / ops.pi) / w0 * ops.exp(-r2 * t / w0**2)
    phase = k * r2 * z / (2 * (z**2 + zr**2)) - ops.atan(zeta)
    return amplitude, phase


def mode_factor(x, y, z, p: int, l: int, waist_m, rayleigh_range_m, ops) -> Complex:
    """The (p, l)-dependent factor of LG_{p,l}: a polynomial in x, y times a relative Gouy phase.

    ``sqrt(p! / (p + |l|)!) (sqrt2 (x +- i y) h / w0)^|l| L_p^|l|(2 r^2 t / w0^2) (g^2)^p`` with
    ``h = (1 - i zeta) t`` and t, g^2 of :func:`_focal_factors`: (sqrt2 / w)^|l| (x +- i y)^|l|
    exp(-i |l| arctan zeta) = (sqrt2 (x +- i y) h / w0)^|l| and exp(-2 i p arctan zeta) = (g^2)^p,
    so that no transcendental function of the position is needed.
    """
    n = abs(l)
    w0 = waist_m
    zeta, t, g2 = _focal_factors(z, rayleigh_range_m, ops)
    r2 = x**2 + y**2
    value: Complex = (ops.sqrt(math.factorial(p)) / ops.sqrt(math.factorial(p + n)), 0)
    if n:
        scale = ops.sqrt(2) * t / w0
        # sqrt2 (x +- i y) (1 - i zeta) t / w0
        step = (scale * (x + (zeta * y if l > 0 else -zeta * y)),
                scale * ((y if l > 0 else -y) - zeta * x))
        for _ in range(n):
            value = _cmul(value, step)
    if p:
        rho2 = 2 * r2 * t / w0**2
        laguerre = sum((-1) ** j * math.comb(p + n, p - j) * rho2**j / math.factorial(j)
                       for j in range(p + 1))
        value = (value[0] * laguerre, value[1] * laguerre)
        for _ in range(p):
            value = _cmul(value, g2)
    return value


def lg_mode(x, y, z, p: int, l: int, waist_m, rayleigh_range_m, wavenumber_per_m, ops) -> Complex:
    """Normalised LG_{p,l} mode at (x, y, z) [m] as a (real, imaginary) pair [1/m].

    Evaluated as :func:`common_factor` times :func:`mode_factor` (the expression of the module
    docstring, factored).

    Parameters
    ----------
    x, y, z : backend scalars
        Position [m] (lab frame; z along the beam, focus at z = 0).
    p, l : int
        Radial and azimuthal indices.
    waist_m, rayleigh_range_m, wavenumber_per_m : float or backend scalars
        w0 [m], z_R [m] and k [1/m].
    ops : namespace
        Backend with ``exp, sqrt, atan, cos, sin, pi``.
    """
    amplitude, phase = common_factor(x, y, z, waist_m, rayleigh_range_m, wavenumber_per_m, ops)
    m = mode_factor(x, y, z, p, l, waist_m, rayleigh_range_m, ops)
    value = _cmul(m, (ops.cos(phase), ops.sin(phase)))
    return (amplitude * value[0], amplitude * value[1])


def mode_coefficients(beam, theta, ops, time_s=None) -> list[Complex]:
    """Coefficient of each mode in the normalised field: amplitude / sqrt(norm) exp(-i l theta).

    With ``time_s`` given, each coefficient also carries its optical frequency-shift phase
    ``exp(-2 pi i delta t)``. Depends on the saddle angle (and time) only, not on the position.
    """
    norm = ops.sqrt(beam.norm)
    coefficients = []
    for mode in beam.modes:
        angle = mode.l * theta
        if time_s is not None:
            angle = angle + 2 * math.pi * mode.frequency_shift_hz * time_s
        rotation = (ops.cos(angle), -ops.sin(angle))
        c = (mode.amplitude.real / norm, mode.amplitude.imag / norm)
        coefficients.append(_cmul(c, rotation))
    return coefficients


def superposition_factored(beam: BeamSpec, x, y, z, theta, ops, time_s=None) -> tuple:
    """The normalised field as ``((re V, im V), phase)`` with U = V exp(i phase).

    ``phase`` is the position-dependent phase common to all modes (:func:`common_factor`), so that
    ``|U|^2 = |V|^2`` and Im(U* grad U) = |V|^2 grad(phase) + Im(V* grad V): intensity and energy
    flow need no trigonometric function of the position.
    """
    amplitude, phase = common_factor(x, y, z, beam.waist_m, beam.rayleigh_range_m,
                                     beam.wavenumber_per_m, ops)
    total: Complex = (0, 0)
    coefficients = mode_coefficients(beam, theta, ops, time_s)
    for mode, c in zip(beam.modes, coefficients, strict=True):
        term = _cmul(c, mode_factor(x, y, z, mode.p, mode.l, beam.waist_m, beam.rayleigh_range_m,
                                    ops))
        total = (total[0] + term[0], total[1] + term[1])
    return (amplitude * total[0], amplitude * total[1]), phase


def superposition(beam: BeamSpec, x, y, z, theta, ops, time_s=None) -> Complex:
    """Normalised field U of the beam rotated by the saddle angle ``theta`` [rad].

    ``|U|^2`` integrates to 1 over a transverse plane, so the intensity is ``I = P |U|^2``.
    With ``time_s`` given, each mode also carries its optical frequency-shift phase
    ``exp(-2 pi i delta t)``. Computed as V exp(i phase) (:func:`superposition_factored`).
    """
    v, phase = superposition_factored(beam, x, y, z, theta, ops, time_s)
    return _cmul(v, (ops.cos(phase), ops.sin(phase)))


def intensity(beam: BeamSpec, x, y, z, theta, ops, time_s=None):
    """Intensity I = P |U|^2 [W/m^2] at (x, y, z) for saddle angle ``theta``."""
    (re, im), _ = superposition_factored(beam, x, y, z, theta, ops, time_s)
    return beam.power_W * (re**2 + im**2)


def frequency_shift_for_rotation(l: int, omega_rad_s: float) -> float:
    """Optical frequency shift [Hz] of an LG mode of index ``l`` that makes the pattern rotate at Omega.

    The mode picks up exp(-2 pi i delta t), which equals the saddle-angle factor exp(-i l theta) for
    theta = Omega t when delta = l Omega / (2 pi). For the saddle beam the l = +-2 components are
    shifted by +-Omega/pi relative to the Gaussian: a rotation at Omega/2pi = 280 kHz needs
    +-560 kHz, and an AOM detuning delta between them rotates the saddle at delta/2.
    """
    return l * omega_rad_s / (2.0 * math.pi)


def beam_spec(setup) -> BeamSpec:
    """The :class:`BeamSpec` of a validated :class:`saddlectl.config.schema.Setup`."""
    laser = setup.laser
    waist = laser.waist if laser.waist is not None else laser.wavelength / (
        math.pi * laser.numerical_aperture)
    modes = tuple(ModeSpec(m.p, m.l, m.complex_amplitude, m.frequency_shift)
                  for m in setup.beam.modes)
    return BeamSpec(modes=modes, waist_m=waist, wavelength_m=laser.wavelength, power_W=laser.power)
