"""The technical-noise model of the linearised trap, shared by the white and the coloured responses.

The sources are those of a setup's ``noise:`` section (:mod:`saddlectl.physics.technical_noise`),
each a one-sided PSD per Hz; white noise of one-sided PSD ``S`` has delta-correlation ``S / 2``.
About the equilibrium, with the lab-frame Jacobian ``A(t) = J0 + p(t) dJ(theta(t))``
(:class:`~saddlectl.stability.lab_frame.JacobianSeries`; ``p(t)`` the power modulation):

* **relative intensity** ``eps(t) = dP/P`` [1/Hz]: the optical force scales with ``1 + eps``, so
  ``A -> A + eps M_I`` with ``M_I(t) = p(t) dJ(theta(t))`` (multiplicative, parametric noise);
* **rotation phase** ``phi(t)`` [rad^2/Hz]: the saddle stands at ``theta + phi``, so
  ``A -> A + phi M_phi`` with ``M_phi(t) = p(t) d dJ / d theta`` (multiplicative);
* **pointing** ``delta(t) = (dx, dy)`` [m^2/Hz per axis]: the beam is displaced as a whole, the force
  is ``F(r - delta)``, an additive input ``G(t) delta`` with ``G = -p(t) dJ(theta)[:, :2]``.

Gas and photon recoil add the white force noise of :attr:`~saddlectl.model.TrapModel.force_psd_two_sided`.
These are the terms the simulator's plant applies (:mod:`saddlectl.simulator.plant`), linearised.

Heating rates
    Per normal mode of the rotating-frame Hamiltonian (:mod:`saddlectl.quantum.normal_modes`),
    ``dn_k/dt`` [quanta/s] of the noise term alone, evaluated at a reference covariance (by default
    the stationary state without technical noise, gas and recoil only) and averaged over a period;
    multiplicative noise heats in proportion to the state's energy.

The responses: white levels exactly (:mod:`saddlectl.stability.noise_response`, which also holds
the one dispatch, :func:`~saddlectl.stability.noise_response.technical_noise_response`), coloured spectra to
second order (:mod:`saddlectl.stability.coloured_noise`); both return a :class:`NoiseResponse`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import constants as sc

from saddlectl.errors import ConfigError
from saddlectl.linear.gaussian import white_force_psd
from saddlectl.quantum.normal_modes import NormalModes
from saddlectl.stability.lab_frame import PeriodicLinearModel, lab_frame_system

__all__ = [
    "MULTIPLICATIVE",
    "SOURCES",
    "NoiseLevels",
    "NoiseResponse",
    "additive_diffusion",
    "occupation_rates",
    "optical_derivative",
    "optical_part",
    "require_trapping",
    "trapping_system",
    "white_level",
    "white_levels",
]

#: noise sources, in the order of :class:`NoiseLevels`
SOURCES = ("relative_intensity", "rotation_phase", "pointing")
#: the sources that multiply the state (parametric noise)
MULTIPLICATIVE = ("relative_intensity", "rotation_phase")


@dataclass(frozen=True)
class NoiseLevels:
    """White one-sided PSD levels of the technical-noise sources.

    Attributes
    ----------
    relative_intensity : float
        One-sided PSD of ``dP/P`` [1/Hz].
    rotation_phase : float
        One-sided PSD of the rotation angle's phase noise [rad^2/Hz].
    pointing : tuple of 2 floats
        One-sided PSD of the beam position along lab x and y [m^2/Hz], each axis independent.
    phase_variance_rad2 : float
        Variance of the phase noise over its whole band [rad^2] (white noise of level S up to a
        frequency f_max has S f_max): it averages the saddle over angle, ``<dJ(theta + phi)>``
        (:func:`optical_part`), a deterministic second-order effect. The fluctuations are treated
        to first order in phi, valid for ``(2 sigma)^2 << 1``.
    """

    relative_intensity: float = 0.0
    rotation_phase: float = 0.0
    pointing: tuple[float, float] = (0.0, 0.0)
    phase_variance_rad2: float = 0.0

    def __post_init__(self):
        values = (self.relative_intensity, self.rotation_phase, *self.pointing, self.phase_variance_rad2)
        if len(self.pointing) != 2 or not all(math.isfinite(v) and v >= 0 for v in values):
            raise ConfigError(f"noise levels: got {self}, expected finite PSDs >= 0 "
                              "(pointing as two values, x and y)")

    @classmethod
    def only(cls, source: str, level: float) -> NoiseLevels:
        """One source at ``level`` (pointing: on both transverse axes), the others off."""
        if source not in SOURCES:
            raise ConfigError(f"source: got {source!r}, expected one of {', '.join(SOURCES)}")
        if source == "pointing":
            return cls(pointing=(float(level), float(level)))
        return cls(**{source: float(level)})


@dataclass(frozen=True, eq=False)
class NoiseResponse:
    """Stationary response of the linearised trap to technical noise.

    Attributes
    ----------
    method : str
        How it was computed (white exact or coloured second order).
    omega_rad_s : float
        Mean rotation rate [rad/s].
    modes : NormalModes
        The rotating-frame normal modes the occupations and rates refer to.
    ms_stable : bool
        Whether the second moments stay bounded (mean-square stability).
    growth_rate_per_s : float
        Largest growth rate of the second moments [1/s] (negative when stable).
    covariance_lab : ndarray (6, 6)
        Stationary lab-frame covariance about the equilibrium, averaged over a period [m^2, m^2/s,
        m^2/s^2]; NaN when not mean-square stable.
    covariance_rotating : ndarray (6, 6)
        The same in the rotating frame (state ``[r', v']``), averaged over a period.
    covariance_lab_t0 : ndarray (6, 6)
        Stationary lab-frame covariance at t = 0 of the drive (phase 0 of the period) [SI], the
        state to start a stationary ensemble from; NaN when unstable.
    occupations : ndarray (3,)
        Stationary occupation per normal mode (period average); NaN when unstable.
    reference_occupations : ndarray (3,)
        Occupations of the reference state the heating rates are evaluated at.
    heating_rates_quanta_per_s : dict of str to ndarray (3,)
        ``dn_k/dt`` [quanta/s] of each technical-noise source alone at the reference state.
    """

    method: str
    omega_rad_s: float
    modes: NormalModes
    ms_stable: bool
    growth_rate_per_s: float
    covariance_lab: np.ndarray
    covariance_rotating: np.ndarray
    occupations: np.ndarray
    reference_occupations: np.ndarray
    covariance_lab_t0: np.ndarray
    heating_rates_quanta_per_s: dict = field(default_factory=dict)

    @property
    def position_variance_m2(self) -> np.ndarray:
        """Stationary lab-frame ``<x^2>, <y^2>, <z^2>`` [m^2] (period average)."""
        return np.diag(self.covariance_lab)[:3].copy()


# ------------------------------------------------------------------------------- the noise terms
def optical_part(series, theta_rad, *, phase_variance_rad2: float = 0.0) -> np.ndarray:
    """``dJ`` (..., 6, 6) of a :class:`JacobianSeries` averaged over a Gaussian phase jitter.

    ``<dJ(theta + phi)>`` for ``phi ~ N(0, sigma^2)``: harmonic ``m`` scaled by
    ``exp(-m^2 sigma^2 / 2)`` (exact); ``sigma^2 = 0`` gives ``dJ(theta)``.

    Parameters
    ----------
    series : JacobianSeries
    theta_rad : float or ndarray
        Saddle angles [rad].
    phase_variance_rad2 : float
        ``sigma^2`` [rad^2], the phase noise's variance over its whole band.
    """
    theta_rad = np.asarray(theta_rad, float)
    m = series.harmonics
    angles = theta_rad[..., None] * m
    w = np.exp(-0.5 * m**2 * phase_variance_rad2)
    return (np.einsum("...h,hij->...ij", w * np.cos(angles), series.cos)
            + np.einsum("...h,hij->...ij", w * np.sin(angles), series.sin))


def optical_derivative(series, theta_rad, *, phase_variance_rad2: float = 0.0) -> np.ndarray:
    """``d dJ / d theta`` (..., 6, 6) [1/s^2 per rad] of :func:`optical_part` at ``theta_rad`` [rad]."""
    theta_rad = np.asarray(theta_rad, float)
    m = series.harmonics
    angles = theta_rad[..., None] * m
    w = m * np.exp(-0.5 * m**2 * phase_variance_rad2)
    return (np.einsum("...h,hij->...ij", -w * np.sin(angles), series.cos)
            + np.einsum("...h,hij->...ij", w * np.cos(angles), series.sin))


def occupation_rates(modes: NormalModes, rate_rotating) -> np.ndarray:
    """``dn_k/dt`` [quanta/s] (3,) of a rate of change of the rotating-frame state covariance.

    The linear part of :meth:`NormalModes.occupations` (without its ``-1/2``, which would swamp a
    small rate in rounding): ``(D_zeta[X_k, X_k] + D_zeta[P_k, P_k]) / (2 hbar)``.

    Parameters
    ----------
    modes : NormalModes
    rate_rotating : ndarray (6, 6)
        ``dC'/dt`` of the rotating-frame state ``[r', v']`` [m^2/s, m^2/s^2, m^2/s^3].
    """
    d = np.diagonal(modes.mode_covariance(rate_rotating))
    return (d[:3] + d[3:]) / (2.0 * sc.hbar)


def additive_diffusion(model, recoil: bool | None) -> np.ndarray:
    """``Q0 = diag(0, 0, 0, S_F / m^2)`` (6 x 6): gas and recoil force noise of the lab state [m^2/s^3].

    Parameters
    ----------
    model : TrapModel
    recoil : bool or None
        Include photon recoil (None: the setup's ``forces.photon_recoil``).
    """
    q = np.zeros((6, 6))
    q[3:, 3:] = np.diag(white_force_psd(model, recoil=recoil)) / model.mass_kg**2
    return q


def require_trapping(model, omega_rad_s: float) -> None:
    """Refuse (ConfigError) a rate [rad/s] at which the ideal saddle's rotating-frame motion is unstable."""
    if model.max_real_eigenvalue(float(omega_rad_s)) >= 0:
        raise ConfigError(f"omega_rad_s: {omega_rad_s:.6g} rad/s does not trap (Omega_c = "
                          f"{model.omega_c_numerical():.6g} rad/s); expected a rotation rate above "
                          "Omega_c")


def trapping_system(model, omega_rad_s: float) -> PeriodicLinearModel:
    """The lab-frame periodic linear model at mean rate ``omega_rad_s`` [rad/s] (> 0, checked)."""
    omega_rad_s = float(omega_rad_s)
    if not math.isfinite(omega_rad_s) or omega_rad_s <= 0:
        raise ConfigError(f"omega_rad_s: got {omega_rad_s!r}, expected a rotation rate > 0 rad/s")
    return lab_frame_system(model, omega_rad_s, frame="lab")


# ------------------------------------------------------------------------- spectra -> levels
def white_level(spectrum) -> float | None:
    """The level [unit/Hz] of a flat, unbanded power law (a white spectrum), else None."""
    if spectrum.is_table or spectrum.exponent != 0 or spectrum.band_hz is not None:
        return None
    return float(spectrum.level)


def white_levels(spectra, *, bandwidth_hz: float) -> NoiseLevels | None:
    """:class:`NoiseLevels` of technical-noise spectra that are all white (else None).

    Parameters
    ----------
    spectra : mapping
        By channel (:attr:`TechnicalNoise.spectra <saddlectl.physics.technical_noise.TechnicalNoise>`).
    bandwidth_hz : float
        Upper edge of the white phase noise [Hz] (the simulator's ``1 / (2 dt_s)``): its variance
        ``S bandwidth`` goes into ``phase_variance_rad2``.
    """
    levels = {channel: white_level(s) for channel, s in dict(spectra).items()}
    if any(level is None for level in levels.values()):
        return None
    phase = levels.get("rotation_phase", 0.0)
    return NoiseLevels(relative_intensity=levels.get("relative_intensity", 0.0), rotation_phase=phase,
                       pointing=(levels.get("pointing_x", 0.0), levels.get("pointing_y", 0.0)),
                       phase_variance_rad2=phase * float(bandwidth_hz))
