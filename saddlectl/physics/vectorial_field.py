"""Vectorial focus of an LG superposition by an aplanatic lens (Debye / Richards–Wolf), as plane waves.

The paraxial model (:mod:`saddlectl.physics.field`) is exact only for NA -> 0. This module focuses the
same superposition of Laguerre–Gauss modes with an aplanatic lens of numerical aperture NA in the
Debye approximation (Richards & Wolf, Proc. R. Soc. A 253, 358 (1959); Novotny & Hecht, *Principles
of Nano-Optics*, 2nd ed., ch. 3.6, eqs. 3.47–3.68; Youngworth & Brown, Opt. Express 7, 77 (2000)) and
writes the focal field as a finite **sum of plane waves**

    E(r) = sum_l exp(-i l theta_s) sum_j a_{l,j} exp(i k_j . r),   H(r) likewise with b_{l,j},

k_j = k (sin th cos ph, sin th sin ph, cos th) on a quadrature grid in (th, ph). Only cos and sin of
linear forms of (x, y, z) appear, so the same expression runs on numpy and on CasADi SX/MX (forces and
curvatures by automatic differentiation), and on any backend offering ``cos, sin`` (e.g. ``math``).

Physics
-------
* Pupil field of mode (p, l): LG_pl of field.py at its waist, evaluated at the pupil radius
  rho = f sin th (sine condition), with one pupil waist w_p = f0 f NA for all modes (f0 =
  ``filling_factor``). Each LG has unit power in the pupil plane, so equal amplitudes mean equal
  power before the aperture. The focal length f drops out.
* The beam's amplitudes are **focal-plane** amplitudes, as in the paraxial model: the pupil carries
  mode (p, l) with the extra Gouy factor (-i)^(2p+|l|) (the focal field of a pupil LG_pl is
  i^(2p+|l|) LG_pl, Hankel transform), so that for NA -> 0 the focus is the paraxial field of the
  same ``BeamSpec`` with waist w0 = lambda f / (pi w_p) = lambda / (pi NA f0)
  (:meth:`Lens.paraxial_waist_m`). Azimuths are those of the focal space (the image inversion of the
  lens, a factor (-1)^l per mode, is absorbed in this definition).
* Aplanatic apodisation sqrt(cos th); the pupil field's radial component goes to the p direction
  n_th = (cos th cos ph, cos th sin ph, -sin th), the azimuthal one to n_ph = (-sin ph, cos ph, 0)
  (Novotny–Hecht eq. 3.47). Pupil polarisation: linear at an angle psi from x, or circular
  (x + i y)/sqrt2, whose real field turns from x towards y (spin +hbar per photon along +z).
* The global phase is chosen so that the focal field is E = sqrt(2 Z0 P) U exp(i k z) x_hat +
  O(NA) for NA -> 0, with U the paraxial field of field.py: the Richards–Wolf prefactor
  i k f exp(-i k f) / (2 pi) is replaced by k f / (2 pi).
* Aperture: ``aperture=True`` clips at sin th_max = NA; ``aperture=False`` is an unclipped
  aplanatic lens, whose angular spectrum runs up to th -> pi/2 (the pupil up to rho = f). In both
  cases the pupil is also truncated where every mode's amplitude is below 1e-13 of its peak, so that
  the quadrature covers only the part of the pupil that matters.
* Power: ``beam.power_W`` is the power **through the focal plane** (reaching the focus). The pupil
  power is power / ``transmission``; transmission is the fraction of the pupil power inside the
  clipping radius (with ``aperture=False`` that is rho < f, i.e. 1 up to exp(-2 / (f0 NA)^2)).
* Vacuum focal space (n = 1): H_j = (k_j / k) x E_j / Z0, Z0 = 1 / (eps0 c).

Units and conventions
---------------------
Time dependence exp(-i omega t), propagation exp(+i k z); E and H are complex amplitudes [V/m],
[A/m] (physical field Re(E exp(-i omega t))). :func:`intensity` returns |E|^2 [V^2/m^2]: the
gradient force on a dipole of polarisability alpha is (Re alpha / 4) grad |E|^2, and the
paraxial model's intensity [W/m^2] is (c eps0 / 2) |E|^2 = |E|^2 / (2 Z0) (:func:`intensity_W_m2`).
:func:`poynting` returns the time-averaged S = (1/2) Re(E x H*) [W/m^2].

Quadrature
----------
Gauss–Legendre in th over [0, th_cut], th_cut = min(th_clip, the pupil truncation); when th_cut =
pi/2 in tau with th = (pi/2)(1 - (1 - tau)^2), which makes sqrt(cos th) dth smooth at th = pi/2
(its branch point would otherwise cost algebraic convergence). In ph the uniform (trapezoidal,
spectrally accurate) rule with ph_j = 2 pi j / n_phi. The defaults n_theta = 40, n_phi = 48
(1920 plane waves) give a field error below 2e-10 of the peak |E| within 3 wavelengths of the
focus (below 3e-9 within 4, ~2e-6 at 5 wavelengths) for every case checked: saddle beam, NA 0.2 -
0.95, f0 0.3 - 3, with and without aperture (reference: 140 x 160 nodes). Farther out more nodes
are needed: n_phi ~ k r sin th_cut + 2 max|l| + 20, n_theta about the same.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import constants as sc

from saddlectl.errors import ConfigError
from saddlectl.physics.field import BeamSpec

#: impedance of free space Z0 = 1 / (eps0 c) [ohm]
IMPEDANCE_OHM = 1.0 / (sc.epsilon_0 * sc.c)
#: pupil amplitudes below this fraction of their peak are left out of the quadrature
PUPIL_TAIL = 1e-13
#: points per numpy chunk times plane waves (memory bound of one evaluation)
_CHUNK_ELEMENTS = 1 << 21


@dataclass(frozen=True)
class Lens:
    """An aplanatic focusing lens in vacuum and the polarisation of the pupil field.

    Parameters
    ----------
    numerical_aperture : float
        sin th_max of the aperture (vacuum), in (0, 1).
    filling_factor : float
        f0 = w_pupil / (f NA) (> 0): the pupil waist in units of the aperture radius f NA.
    aperture : bool
        True: the aperture clips the pupil at sin th = NA. False: unclipped (the whole pupil field
        up to rho = f, th -> pi/2).
    polarization : str or float
        ``"x"``, ``"y"``, ``"circular"`` ((x + i y)/sqrt2) or a linear angle psi [rad] from x.
    n_theta, n_phi : int
        Quadrature nodes in th (Gauss–Legendre, module docstring) and in ph (uniform; a multiple of 4
        keeps the x -> -x and y -> -y mirror symmetries exact). The defaults (1920 plane waves) give
        a field error below 2e-10 of the peak within 3 wavelengths of the focus (module docstring).
    """

    numerical_aperture: float
    filling_factor: float
    aperture: bool = True
    polarization: str | float = "x"
    n_theta: int = 40
    n_phi: int = 48

    def __post_init__(self):
        if not 0.0 < self.numerical_aperture < 1.0:
            raise ConfigError(f"Lens.numerical_aperture: got {self.numerical_aperture!r}, expected a "
                              "number in (0, 1) (vacuum focal space)")
        if not self.filling_factor > 0.0:
            raise ConfigError(f"Lens.filling_factor: got {self.filling_factor!r}, expected a positive "
                              "number f0 = w_pupil / (f NA)")
        if isinstance(self.polarization, str):
            if self.polarization not in ("x", "y", "circular"):
                raise ConfigError(f"Lens.polarization: got {self.polarization!r}, expected 'x', 'y', "
                                  "'circular' or an angle in rad")
        elif not isinstance(self.polarization, int | float) or not math.isfinite(self.polarization):
            raise ConfigError(f"Lens.polarization: got {self.polarization!r}, expected a finite angle")
        for name in ("n_theta", "n_phi"):
            value = getattr(self, name)
            if not isinstance(value, int | np.integer) or value < 2:
                raise ConfigError(f"Lens.{name}: got {value!r}, expected an integer >= 2")

    @property
    def polarization_vector(self) -> tuple[complex, complex]:
        """Unit Jones vector (e_x, e_y) of the pupil field."""
        if self.polarization == "x":
            return (1.0 + 0j, 0j)
        if self.polarization == "y":
            return (0j, 1.0 + 0j)
        if self.polarization == "circular":
            return (1 / math.sqrt(2) + 0j, 1j / math.sqrt(2))
        psi = float(self.polarization)
        return (math.cos(psi) + 0j, math.sin(psi) + 0j)

    def paraxial_waist_m(self, wavelength_m: float) -> float:
        """Focal waist of the paraxial limit, w0 = lambda f / (pi w_p) = lambda / (pi NA f0) [m].

        The Fourier transform of the pupil Gaussian exp(-rho^2 / w_p^2) with rho = f sin th ~ f th
        is exp(-k^2 r^2 w_p^2 / (4 f^2)) = exp(-r^2 / w0^2). ``wavelength_m`` is the vacuum
        wavelength [m].
        """
        return wavelength_m / (math.pi * self.numerical_aperture * self.filling_factor)


@dataclass(frozen=True)
class PlaneWaves:
    """The plane-wave quadrature of one beam focused by one lens.

    Attributes
    ----------
    wavevectors : ndarray (N, 3)
        k_j [1/m], |k_j| = k.
    e_amplitudes : ndarray (n_modes, N, 3) complex
        Electric amplitude a_{m,j} [V/m] of mode m (order of ``beam.modes``) in plane wave j,
        including the beam's amplitude; for theta_s = 0 the field is E = sum_m sum_j a_{m,j}
        exp(i k_j . r), and the power through the focal plane is ``power_W``.
    h_amplitudes : ndarray (n_modes, N, 3) complex
        Magnetic amplitudes [A/m], (k_j / k) x a_{m,j} / Z0.
    mode_l : tuple of int
        Azimuthal index l of each mode (the saddle angle multiplies mode m by exp(-i l theta_s)).
    transmission : float
        Fraction of the pupil power that reaches the focus (inside sin th < NA with the aperture;
        inside sin th < 1 without).
    solid_angles : ndarray (N,)
        Quadrature weight sin th dth dph of each plane wave [sr] (for Parseval's identity).
    wavelength_m, power_W : float
        Vacuum wavelength [m] and power through the focal plane [W].
    """

    wavevectors: np.ndarray
    e_amplitudes: np.ndarray
    h_amplitudes: np.ndarray
    mode_l: tuple[int, ...]
    transmission: float
    solid_angles: np.ndarray
    wavelength_m: float
    power_W: float

    @property
    def n_waves(self) -> int:
        """Number N of plane waves."""
        return int(self.wavevectors.shape[0])


def pupil_profile(p: int, l: int, sigma):
    """Radial part of the pupil mode, w_p LG_pl exp(-i l ph) at its waist (real, dimensionless).

    sqrt(2 p! / (pi (p+|l|)!)) (sqrt2 sigma)^|l| L_p^|l|(2 sigma^2) exp(-sigma^2) with ``sigma`` =
    rho / w_p (numpy array); its square integrates to 1 over the plane in units of w_p^2 (unit pupil
    power per mode), as LG_pl of :mod:`saddlectl.physics.field` at z = 0.
    """
    n = abs(l)
    sigma = np.asarray(sigma, float)
    s2 = 2 * sigma**2
    laguerre = sum((-1) ** j * math.comb(p + n, p - j) * s2**j / math.factorial(j) for j in range(p + 1))
    norm = math.sqrt(2 * math.factorial(p) / (math.pi * math.factorial(p + n)))
    return norm * np.sqrt(s2) ** n * laguerre * np.exp(-(sigma**2))


def _pupil_cutoff(beam: BeamSpec) -> float:
    """sigma beyond which every mode's pupil amplitude is below PUPIL_TAIL of its peak."""
    sigma = np.linspace(0.0, 12.0, 12001)
    cut = 0.0
    for mode in beam.modes:
        profile = np.abs(pupil_profile(mode.p, mode.l, sigma))
        above = np.nonzero(profile >= PUPIL_TAIL * profile.max())[0]
        cut = max(cut, sigma[min(above[-1] + 1, sigma.size - 1)])
    return float(cut)


def _angular_grid(s_cut: float, n_theta: int, n_phi: int):
    """Nodes (sin th, cos th, weight of sqrt(cos th) sin th dth, weight of sin th dth, ph, dph).

    th_cut < pi/2: Gauss–Legendre in th over [0, th_cut] (the integrand is smooth in th).
    th_cut = pi/2: Gauss–Legendre in tau over [0, 1] with th = (pi/2) (1 - (1 - tau)^2). Then
    cos th = sin((pi/2) (1 - tau)^2) and dth = pi (1 - tau) dtau, so sqrt(cos th) dth/dtau is
    smooth at tau = 1 (the branch point of sqrt(cos th) at th = pi/2 is gone), while near th = 0
    the map is linear (dth/dtau = pi) and keeps the resolution of plain th.
    """
    x, w = np.polynomial.legendre.leggauss(n_theta)
    if s_cut < 1.0:
        theta_cut = math.asin(s_cut)
        theta = theta_cut * (x + 1) / 2
        sin_theta, cos_theta = np.sin(theta), np.cos(theta)
        solid_weight = sin_theta * theta_cut / 2 * w
        apodised_weight = np.sqrt(cos_theta) * solid_weight
    else:
        gap = (1 - x) / 2  # 1 - tau
        rest = math.pi / 2 * gap**2  # pi/2 - th
        sin_theta, cos_theta = np.cos(rest), np.sin(rest)
        jacobian = math.pi * gap / 2 * w  # dth = pi (1 - tau) dtau, dtau = dx / 2
        solid_weight = sin_theta * jacobian
        apodised_weight = np.sqrt(cos_theta) * solid_weight
    phi = 2 * np.pi * np.arange(n_phi) / n_phi
    return sin_theta, cos_theta, apodised_weight, solid_weight, phi, 2 * np.pi / n_phi


def plane_waves(beam: BeamSpec, lens: Lens) -> PlaneWaves:
    """The plane-wave representation of ``beam`` focused by ``lens``.

    Parameters
    ----------
    beam : BeamSpec
        Modes (p, l, amplitude: focal-plane amplitudes as in the paraxial model), ``wavelength_m``
        [m] and ``power_W`` [W] (the power through the focal plane). ``beam.waist_m`` is not used:
        the focal spot is set by the lens (its paraxial limit is :meth:`Lens.paraxial_waist_m`).
        Frequency shifts of the modes are not used either (use theta_s, or l Omega t).
    lens : Lens
        Aperture, filling factor, polarisation and quadrature.

    Returns
    -------
    PlaneWaves
    """
    if not beam.modes:
        raise ConfigError("beam.modes: got no modes, expected at least one LG mode")
    if beam.norm <= 0:
        raise ConfigError("beam.modes: the amplitudes sum to zero power; expected a nonzero field")
    na, f0 = lens.numerical_aperture, lens.filling_factor
    k = 2 * math.pi / beam.wavelength_m
    s_clip = na if lens.aperture else 1.0
    s_cut = min(s_clip, f0 * na * _pupil_cutoff(beam))
    sin_t, cos_t, w_apod, w_solid, phi, w_phi = _angular_grid(s_cut, lens.n_theta, lens.n_phi)
    st, ct = sin_t[:, None], cos_t[:, None]  # (n_theta, 1) against phi (n_phi,)
    cp, sp = np.cos(phi)[None, :], np.sin(phi)[None, :]
    kvec = k * np.stack(np.broadcast_arrays(st * cp, st * sp, ct + 0 * cp), axis=-1).reshape(-1, 3)

    # refracted polarisation of the pupil Jones vector: radial -> n_theta, azimuthal -> n_phi
    ex, ey = lens.polarization_vector
    e_rho, e_phi = ex * cp + ey * sp, -ex * sp + ey * cp
    vec = np.stack(np.broadcast_arrays(e_rho * ct * cp - e_phi * sp, e_rho * ct * sp + e_phi * cp,
                                       -e_rho * st), axis=-1)  # (n_theta, n_phi, 3)
    weight = (w_apod[:, None] * w_phi) * np.ones_like(cp)  # sqrt(cos th) sin th dth dph
    solid = (w_solid[:, None] * w_phi * np.ones_like(cp)).reshape(-1)

    # Richards–Wolf prefactor k f / (2 pi) with E_inc = sqrt(2 Z0 P_pupil) LG, LG = profile / w_p,
    # w_p = f0 f NA, for a pupil power of 1 W (rescaled below)
    prefactor = k / (2 * math.pi) * math.sqrt(2 * IMPEDANCE_OHM) / (f0 * na)
    sigma = sin_t / (f0 * na)
    norm = math.sqrt(beam.norm)
    amplitudes = []
    for mode in beam.modes:
        order = 2 * mode.p + abs(mode.l)
        c = complex(mode.amplitude) / norm * (-1j) ** order
        scalar = c * pupil_profile(mode.p, mode.l, sigma)[:, None] * np.exp(1j * mode.l * phi)[None, :]
        amplitudes.append((prefactor * scalar * weight)[..., None] * vec)
    e_amp = np.stack(amplitudes).reshape(len(beam.modes), -1, 3)

    # power through the focal plane per watt of pupil power (Parseval), then scale to beam.power_W
    transmission = _parseval_power(e_amp.sum(axis=0), solid, k)
    e_amp = e_amp * math.sqrt(beam.power_W / transmission)
    h_amp = np.cross(kvec / k, e_amp) / IMPEDANCE_OHM
    return PlaneWaves(wavevectors=kvec, e_amplitudes=e_amp, h_amplitudes=h_amp,
                      mode_l=tuple(int(m.l) for m in beam.modes), transmission=float(transmission),
                      solid_angles=solid, wavelength_m=float(beam.wavelength_m),
                      power_W=float(beam.power_W))


def _parseval_power(amplitudes: np.ndarray, solid: np.ndarray, k: float) -> float:
    """(2 pi)^2 / (2 Z0 k^2) sum_j |a_j|^2 / dOmega_j: the power of the continuous spectrum [W]."""
    return float((2 * math.pi) ** 2 / (2 * IMPEDANCE_OHM * k**2)
                 * np.sum(np.sum(np.abs(amplitudes) ** 2, axis=-1) / solid))


def focal_plane_power(waves: PlaneWaves, *, theta_rad: float = 0.0) -> float:
    """Power through the focal plane [W] of the continuous angular spectrum the waves sample.

    Parseval's identity for E(x, y, 0) = integral of A(k_x, k_y) exp(i k_perp . r) dk_x dk_y with
    H = k_hat x E / Z0: P = (2 pi)^2 / (2 Z0) integral |A|^2 cos th dk_x dk_y, which for the
    quadrature amplitudes a_j = A_j k^2 cos th_j dOmega_j reads (2 pi)^2 / (2 Z0 k^2) sum_j
    |a_j|^2 / dOmega_j. ``theta_rad`` is the saddle angle [rad] (the power does not depend on it).
    """
    k = 2 * math.pi / waves.wavelength_m
    phases = np.exp(-1j * np.asarray(waves.mode_l) * theta_rad)
    return _parseval_power(np.tensordot(phases, waves.e_amplitudes, axes=1), waves.solid_angles, k)


def _groups(waves: PlaneWaves, which: str) -> list[tuple[int, np.ndarray]]:
    """Amplitudes summed over modes of equal l: [(l, (N, 3) complex)]."""
    source = waves.e_amplitudes if which == "e" else waves.h_amplitudes
    summed: dict[int, np.ndarray] = {}
    for l, amp in zip(waves.mode_l, source, strict=True):
        summed[l] = summed[l] + amp if l in summed else amp
    return list(summed.items())


def _is_numpy(ops) -> bool:
    return getattr(ops, "cos", None) is np.cos


def _is_casadi(ops) -> bool:
    return hasattr(ops, "mtimes") and hasattr(ops, "DM")


def _sums_numpy(x, y, z, theta, waves: PlaneWaves, which: tuple[str, ...]):
    """numpy: {which: (M, 3) complex} and the broadcast shape of the points."""
    x, y, z, theta = np.broadcast_arrays(*(np.asarray(v, float) for v in (x, y, z, theta)))
    shape = x.shape
    points = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=-1)
    theta = theta.ravel()
    kvec = waves.wavevectors
    groups = {w: _groups(waves, w) for w in which}
    out = {w: np.zeros((points.shape[0], 3), complex) for w in which}
    step = max(1, _CHUNK_ELEMENTS // kvec.shape[0])
    for start in range(0, points.shape[0], step):
        sl = slice(start, start + step)
        expo = np.exp(1j * (points[sl] @ kvec.T))  # (m, N)
        for w in which:
            for l, amp in groups[w]:
                out[w][sl] += np.exp(-1j * l * theta[sl])[:, None] * (expo @ amp)
    return out, shape


def _sums_casadi(x, y, z, theta, waves: PlaneWaves, which: tuple[str, ...], ca):
    """CasADi: {which: 3 (re, im) pairs} of 1 x 1 expressions (x, y, z, theta scalars)."""
    kvec = waves.wavevectors
    phase = x * ca.DM(kvec[:, 0]) + y * ca.DM(kvec[:, 1]) + z * ca.DM(kvec[:, 2])
    cos, sin = ca.cos(phase), ca.sin(phase)
    out = {}
    for w in which:
        re_total, im_total = 0, 0
        for l, amp in _groups(waves, w):
            a_re, a_im = ca.DM(amp.real.T), ca.DM(amp.imag.T)  # (3, N)
            re = ca.mtimes(a_re, cos) - ca.mtimes(a_im, sin)
            im = ca.mtimes(a_re, sin) + ca.mtimes(a_im, cos)
            if l:
                c, s = ca.cos(l * theta), -ca.sin(l * theta)
                re, im = c * re - s * im, c * im + s * re
            re_total, im_total = re_total + re, im_total + im
        out[w] = tuple((re_total[i], im_total[i]) for i in range(3))
    return out


def _sums_generic(x, y, z, theta, waves: PlaneWaves, which: tuple[str, ...], ops):
    """Any backend with cos and sin: one term per plane wave (slow; for checks and small grids)."""
    kvec = waves.wavevectors
    out = {}
    phases = [x * float(kx) + y * float(ky) + z * float(kz) for kx, ky, kz in kvec]
    trig = [(ops.cos(ph), ops.sin(ph)) for ph in phases]
    for w in which:
        total = [[0, 0] for _ in range(3)]
        for l, amp in _groups(waves, w):
            part = [[0, 0] for _ in range(3)]
            for (c, s), a in zip(trig, amp, strict=True):
                for i in range(3):
                    ar, ai = float(a[i].real), float(a[i].imag)
                    part[i][0] = part[i][0] + ar * c - ai * s
                    part[i][1] = part[i][1] + ar * s + ai * c
            cr, sr = (ops.cos(l * theta), -ops.sin(l * theta)) if l else (1, 0)
            for i in range(3):
                re, im = part[i]
                total[i][0] = total[i][0] + cr * re - sr * im
                total[i][1] = total[i][1] + cr * im + sr * re
        out[w] = tuple((t[0], t[1]) for t in total)
    return out


def _field_pairs(x, y, z, theta_rad, waves: PlaneWaves, ops, which: tuple[str, ...]):
    """{which: 3 (re, im) pairs} on the backend ``ops``."""
    if _is_casadi(ops):
        return _sums_casadi(x, y, z, theta_rad, waves, which, ops)
    if _is_numpy(ops):
        sums, shape = _sums_numpy(x, y, z, theta_rad, waves, which)
        return {w: tuple((v[:, i].real.reshape(shape), v[:, i].imag.reshape(shape)) for i in range(3))
                for w, v in sums.items()}
    return _sums_generic(x, y, z, theta_rad, waves, which, ops)


def fields(x, y, z, theta_rad, waves: PlaneWaves, ops) -> tuple[tuple, tuple]:
    """Focal fields (E, H) at (x, y, z) for the saddle angle ``theta_rad``.

    Parameters
    ----------
    x, y, z : backend scalars or numpy arrays
        Position [m] (lab frame, focus at the origin, beam along +z). With numpy (``ops`` =
        :data:`saddlectl.physics.field.NUMPY` or ``numpy``) arrays broadcast against each other
        and against ``theta_rad``; with CasADi (``ops`` = ``casadi``) scalars (SX, MX or numbers).
    theta_rad : backend scalar
        Saddle angle theta_s [rad]: mode l is multiplied by exp(-i l theta_s).
    waves : PlaneWaves
        From :func:`plane_waves`.
    ops : namespace
        Backend: numpy (vectorised), casadi (``DM``, ``mtimes``, ``cos``, ``sin``) or any
        namespace with ``cos`` and ``sin`` (e.g. ``math``; one term per plane wave).

    Returns
    -------
    E, H : tuple of 3 (re, im) pairs
        Complex amplitudes of the electric [V/m] and magnetic [A/m] field, components x, y, z.
    """
    pairs = _field_pairs(x, y, z, theta_rad, waves, ops, ("e", "h"))
    return pairs["e"], pairs["h"]


def electric_field(x, y, z, theta_rad, waves: PlaneWaves, ops) -> tuple:
    """E only, as 3 (re, im) pairs [V/m] (arguments as in :func:`fields`)."""
    return _field_pairs(x, y, z, theta_rad, waves, ops, ("e",))["e"]


def intensity(x, y, z, theta_rad, waves: PlaneWaves, ops):
    """|E|^2 [V^2/m^2] at (x, y, z) for the saddle angle ``theta_rad`` (arguments as in :func:`fields`).

    The gradient force on a dipole is (Re alpha / 4) grad |E|^2; multiply by c eps0 / 2 for the
    intensity [W/m^2] of the paraxial model (:func:`intensity_W_m2`).
    """
    e = electric_field(x, y, z, theta_rad, waves, ops)
    return sum(re**2 + im**2 for re, im in e)


def intensity_W_m2(x, y, z, theta_rad, waves: PlaneWaves, ops):
    """(c eps0 / 2) |E|^2 [W/m^2]: the paraxial model's intensity (arguments as in :func:`fields`)."""
    return intensity(x, y, z, theta_rad, waves, ops) / (2 * IMPEDANCE_OHM)


def poynting(x, y, z, theta_rad, waves: PlaneWaves, ops) -> tuple:
    """Time-averaged Poynting vector S = (1/2) Re(E x H*) [W/m^2] as (S_x, S_y, S_z).

    Arguments as in :func:`fields`.
    """
    (ex, ey, ez), (hx, hy, hz) = fields(x, y, z, theta_rad, waves, ops)

    def re_product(a, b):  # Re(a b*)
        return a[0] * b[0] + a[1] * b[1]

    return (0.5 * (re_product(ey, hz) - re_product(ez, hy)),
            0.5 * (re_product(ez, hx) - re_product(ex, hz)),
            0.5 * (re_product(ex, hy) - re_product(ey, hx)))
