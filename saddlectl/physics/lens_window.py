"""The feasibility window of a real lens: the filling factors with a saddle and an axial equilibrium.

Behind an aplanatic lens (:mod:`saddlectl.physics.vectorial_field`) the saddle beam has

* a saddle (anti-trapping along x' at the focus, the orientation-averaged curvature of |E|^2
  positive along x') only below a filling factor f0_max: a fuller pupil focuses the LG00 part
  harder and its curvature wins (:func:`saddle_filling_factor_max`);
* with the scattering force, a stable axial equilibrium only above a filling factor f0_min: a
  weakly focused beam pushes the particle out of the focus (:func:`axial_equilibrium_filling_factor_min`).

A lab can use the window f0_min < f0 < f0_max (none when f0_min >= f0_max). Both limits are pure
functions of the beam, the lens and the particle's polarisability, from the plane-wave sum
evaluated with numpy (analytic derivatives at the axis; no symbolic model), with the criteria of
:class:`saddlectl.model.TrapModel`: the Hessian of the focal intensity averaged over the saddle
angle (16 angles over a half turn), and the first stable zero of the angle-averaged axial force
(8 angles) within 3 z_R of the nominal waist.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
from scipy import constants as sc
from scipy import optimize

from saddlectl.errors import ConfigError
from saddlectl.physics.field import BeamSpec
from saddlectl.physics.vectorial_field import IMPEDANCE_OHM, Lens, PlaneWaves, plane_waves

#: saddle angles of the orientation average of the focal curvature (a half turn) [rad]
HALF_TURN_RAD = np.pi * np.arange(16) / 16
#: saddle angles of the average of the axial force [rad]
AXIAL_ANGLES_RAD = np.pi * np.arange(8) / 8
#: filling factors between which the window limits are searched (the schema allows up to 10)
FILLING_FACTOR_RANGE = (0.1, 4.0)


def _mode_sums(waves: PlaneWaves, theta_rad: float, weights: np.ndarray, which: str = "e") -> np.ndarray:
    """(3,) sum_m exp(-i l_m theta) sum_j weights_j a_mj of E (or H) amplitudes."""
    amps = waves.e_amplitudes if which == "e" else waves.h_amplitudes
    phases = np.exp(-1j * np.asarray(waves.mode_l) * theta_rad)
    return np.einsum("m,mjc,j->c", phases, amps, weights)


def focal_curvature(waves: PlaneWaves) -> np.ndarray:
    """(3,) orientation-averaged diagonal of the Hessian of |E|^2 at the focus [V^2/m^4] (x', y', z).

    ``d_a d_b |E|^2 = 2 Re(E* . d_a d_b E + d_a E* . d_b E)`` of the plane-wave sum at the origin,
    rotated into the saddle's frame and averaged over :data:`HALF_TURN_RAD`; x' > 0 anti-traps.
    """
    k = waves.wavevectors
    total = np.zeros((3, 3))
    for theta in HALF_TURN_RAD:
        e0 = _mode_sums(waves, theta, np.ones(k.shape[0]))
        grad = np.stack([_mode_sums(waves, theta, 1j * k[:, a]) for a in range(3)])
        hess = np.stack([[_mode_sums(waves, theta, -k[:, a] * k[:, b]) for b in range(3)]
                         for a in range(3)])
        h = 2.0 * np.real(np.einsum("c,abc->ab", np.conj(e0), hess) + np.conj(grad) @ grad.T)
        c, s = math.cos(theta), math.sin(theta)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        total += rot.T @ h @ rot
    return np.diag(total / HALF_TURN_RAD.size).copy()


def axial_force_N(waves: PlaneWaves, z_m, *, re_alpha: float, sigma_ext_m2: float,
                  rigid: bool = False) -> np.ndarray:
    """Axial optical force F_z(0, 0, z) [N], averaged over the saddle angle unless ``rigid``.

    ``F = Re(alpha) / (2 c eps0) d_z I + sigma_ext / c S_z`` with ``I = |E|^2 / (2 Z0)`` and
    ``S = Re(E x H*) / 2``, the force of :func:`saddlectl.symbolic.casadi_model.vectorial_expressions`.

    Parameters
    ----------
    waves : PlaneWaves
        The focus.
    z_m : array
        Axial positions [m].
    re_alpha : float
        Re(alpha) [F m^2].
    sigma_ext_m2 : float
        Extinction cross-section [m^2] (0: gradient force only).
    rigid : bool
        The focus rotates rigidly (circular polarisation): no angle average.
    """
    z = np.atleast_1d(np.asarray(z_m, float))
    kz = waves.wavevectors[:, 2]
    phase = np.exp(1j * np.outer(z, kz))  # (n_z, N)
    thetas = np.zeros(1) if rigid else AXIAL_ANGLES_RAD
    force = np.zeros(z.size)
    for theta in thetas:
        mode_phase = np.exp(-1j * np.asarray(waves.mode_l) * theta)
        e_amp = np.einsum("m,mjc->jc", mode_phase, waves.e_amplitudes)
        h_amp = np.einsum("m,mjc->jc", mode_phase, waves.h_amplitudes)
        e, de = phase @ e_amp, (phase * (1j * kz)) @ e_amp
        h = phase @ h_amp
        d_intensity = np.real(np.sum(np.conj(e) * de, axis=1)) / IMPEDANCE_OHM
        s_z = 0.5 * np.real(e[:, 0] * np.conj(h[:, 1]) - e[:, 1] * np.conj(h[:, 0]))
        force += re_alpha / (2 * sc.c * sc.epsilon_0) * d_intensity + sigma_ext_m2 / sc.c * s_z
    return force / thetas.size


def nominal_rayleigh_range_m(wavelength_m: float, lens: Lens) -> float:
    """z_R [m] of the nominal waist max(lambda / (pi NA), lambda / (pi NA f0)) (the model's scale)."""
    waist = max(wavelength_m / (math.pi * lens.numerical_aperture), lens.paraxial_waist_m(wavelength_m))
    return math.pi * waist**2 / wavelength_m


def axial_equilibrium_m(waves: PlaneWaves, lens: Lens, *, re_alpha: float, sigma_ext_m2: float,
                        n_grid: int = 241) -> float:
    """The stable axial equilibrium [m] nearest the focus within 3 z_R, NaN if there is none.

    Parameters as in :func:`axial_force_N`; ``lens`` sets the search range
    (:func:`nominal_rayleigh_range_m`) and whether the focus is rigid.
    """
    rigid = lens.polarization == "circular"
    kwargs = {"re_alpha": re_alpha, "sigma_ext_m2": sigma_ext_m2, "rigid": rigid}
    f0 = float(axial_force_N(waves, 0.0, **kwargs)[0])
    if f0 == 0.0:
        return 0.0
    zr = nominal_rayleigh_range_m(waves.wavelength_m, lens)
    grid = np.linspace(0.0, 3 * zr, n_grid) * math.copysign(1.0, f0)
    values = axial_force_N(waves, grid, **kwargs)
    crossing = np.nonzero(np.sign(values[:-1]) != np.sign(values[1:]))[0]
    if crossing.size == 0:
        return math.nan
    i = crossing[0]
    return float(optimize.brentq(lambda z: float(axial_force_N(waves, z, **kwargs)[0]), grid[i],
                                 grid[i + 1], xtol=1e-15, rtol=1e-12))


@dataclasses.dataclass(frozen=True)
class LensWindow:
    """Result of :func:`lens_window`: the filling factors a real lens can use.

    Attributes
    ----------
    numerical_aperture : float
    saddle_filling_factor_max : float
        Largest f0 with a saddle (NaN: none in :data:`FILLING_FACTOR_RANGE`; inf: all of it).
    axial_equilibrium_filling_factor_min : float
        Smallest f0 with a stable axial equilibrium with the scattering force (NaN: none in the
        range below f0_max, i.e. no window).
    """

    numerical_aperture: float
    saddle_filling_factor_max: float
    axial_equilibrium_filling_factor_min: float

    @property
    def has_window(self) -> bool:
        """Whether some filling factor has both a saddle and an axial equilibrium."""
        return math.isfinite(self.axial_equilibrium_filling_factor_min)


def _first_change(predicate, lo: float, hi: float, n_scan: int, tol: float) -> float:
    """The f0 in [lo, hi] where ``predicate`` first changes from its value at lo (log scan, then
    bisection); inf when it never does."""
    grid = np.geomspace(lo, hi, n_scan)
    first = predicate(grid[0])
    for a, b in itertools.pairwise(grid):
        if predicate(b) != first:
            while b - a > tol * a:
                mid = math.sqrt(a * b)
                a, b = (mid, b) if predicate(mid) == first else (a, mid)
            return 0.5 * (a + b)
    return math.inf


def _waves(beam: BeamSpec, lens: Lens, filling_factor: float) -> PlaneWaves:
    return plane_waves(beam, dataclasses.replace(lens, filling_factor=float(filling_factor)))


def saddle_filling_factor_max(beam: BeamSpec, lens: Lens, *, tol: float = 1e-4) -> float:
    """Largest filling factor f0 with a saddle at the focus (orientation-averaged x' curvature > 0).

    Parameters
    ----------
    beam : BeamSpec
        Modes, wavelength and power.
    lens : Lens
        NA, aperture and polarisation (its filling factor is varied).
    tol : float
        Relative tolerance on f0.

    Returns
    -------
    float
        f0_max (NaN if no f0 of :data:`FILLING_FACTOR_RANGE` has a saddle, inf if all have).
    """
    def saddle(f0):
        return bool(focal_curvature(_waves(beam, lens, f0))[0] > 0)

    lo, hi = FILLING_FACTOR_RANGE
    if not saddle(lo):
        return math.nan
    return _first_change(saddle, lo, hi, 24, tol)


def axial_equilibrium_filling_factor_min(beam: BeamSpec, lens: Lens, *, re_alpha: float,
                                         sigma_ext_m2: float, tol: float = 1e-4) -> float:
    """Smallest filling factor f0 with a stable axial equilibrium (gradient and scattering force).

    Parameters
    ----------
    beam : BeamSpec
        Modes, wavelength and power.
    lens : Lens
        NA, aperture and polarisation (its filling factor is varied).
    re_alpha : float
        Re(alpha) [F m^2] of the particle.
    sigma_ext_m2 : float
        Its extinction cross-section [m^2].
    tol : float
        Relative tolerance on f0.

    Returns
    -------
    float
        f0_min (0.1 or below: every f0 of the range; NaN: none in :data:`FILLING_FACTOR_RANGE`).
    """
    if not re_alpha > 0 or sigma_ext_m2 < 0:
        raise ConfigError(f"re_alpha, sigma_ext_m2: got {re_alpha!r}, {sigma_ext_m2!r}; expected "
                          "a positive polarisability and a non-negative cross-section")

    def held(f0):
        lens_f0 = dataclasses.replace(lens, filling_factor=float(f0))
        return math.isfinite(axial_equilibrium_m(plane_waves(beam, lens_f0), lens_f0,
                                                 re_alpha=re_alpha, sigma_ext_m2=sigma_ext_m2))

    lo, hi = FILLING_FACTOR_RANGE
    if held(lo):
        return lo
    found = _first_change(held, lo, hi, 24, tol)
    return found if math.isfinite(found) else math.nan


def lens_window(beam: BeamSpec, lens: Lens, *, re_alpha: float, sigma_ext_m2: float,
                tol: float = 1e-4) -> LensWindow:
    """Both limits of the window (:func:`saddle_filling_factor_max`,
    :func:`axial_equilibrium_filling_factor_min`); f0_min is NaN when it is not below f0_max."""
    f_max = saddle_filling_factor_max(beam, lens, tol=tol)
    f_min = axial_equilibrium_filling_factor_min(beam, lens, re_alpha=re_alpha,
                                                 sigma_ext_m2=sigma_ext_m2, tol=tol)
    if not (math.isfinite(f_min) and f_min < f_max):
        f_min = math.nan
    return LensWindow(float(lens.numerical_aperture), float(f_max), float(f_min))
