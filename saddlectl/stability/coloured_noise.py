"""Coloured technical noise on the ideal rotating saddle, to second order in the noise.

The noise model (sources, levels, the result) is :mod:`saddlectl.stability.noise_model`; white levels
are solved exactly by :mod:`saddlectl.stability.noise_response`, whose
:func:`~saddlectl.stability.noise_response.technical_noise_response` dispatches between the two.

Coloured noise (second order in the noise)
    For the ideal trap in the rotating frame ``A'``, ``M'`` and the pointing input are constant.
    The second-order cumulant (Bourret / van Kampen) expansion of ``dP/dt = (L0 + eps(t) L1) P``,
    ``L0 P = A'P + PA'^T``, ``L1 P = M'P + PM'^T``, gives

        dP/dt = L0 P + L2 P,    L2 = int_0^inf C(tau) L1 exp(L0 tau) L1 exp(-L0 tau) dtau,

    which in the eigenbasis of ``L0`` (eigenvalues ``Lambda_ab = lambda_a + lambda_b`` of ``A'``)
    needs ``C^(s) = int_0^inf C(tau) exp(s tau) dtau`` at the differences ``s = Lambda - Lambda'``:
    the noise spectrum at the transition frequencies ``Im s / 2 pi`` (sums and differences of the
    mode frequencies), broadened by the damping ``|Re s|``. With ``C^(s) = int S(f) K(f; s) df``,
    ``K = -s / (s^2 + 4 pi^2 f^2)``, this module takes the dissipative part,
    ``int S(f) Re K(f; -|Re s| + i Im s) df`` (integrated exactly over log-spaced bins of the
    spectrum); the principal parts, which shift the mode frequencies at second order, are left out.
    For white noise this is exactly ``S / 4`` and ``L2 P = (S/2) M'PM'^T``: the white result above.
    Pointing noise is additive, for which the stationary injection
    ``D = Y + Y^T``, ``Y = int_0^inf exp(A' tau) G' <delta'(t - tau) delta'(t)^T> G'^T dtau``, is exact;
    a lab-fixed axis seen from the rotating frame has ``<delta'(t - tau) delta'(t)^T> = C(tau)
    R(Omega tau) / 2`` averaged over a turn, so its spectrum enters at the mode frequencies shifted
    by ``+-Omega``. Photon recoil is averaged over a turn here (as in :mod:`saddlectl.quantum.heating`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from saddlectl.errors import ConfigError
from saddlectl.frames import frame_transform
from saddlectl.quantum.normal_modes import normal_modes
from saddlectl.stability.noise_model import (
    MULTIPLICATIVE,
    SOURCES,
    NoiseResponse,
    additive_diffusion,
    occupation_rates,
    optical_derivative,
    optical_part,
    require_trapping,
    trapping_system,
)

__all__ = [
    "band_kernel",
    "band_ms_stability_limits",
    "coloured_response",
    "heating_kernel",
]


def band_kernel(s, f_low_hz, f_high_hz) -> np.ndarray:
    """``int_{f_low}^{f_high} Re K(f; u) df`` with ``K = -u / (u^2 + 4 pi^2 f^2)``, ``u = -|Re s| + i Im s``.

    The share of ``C^(s) = int_0^inf C(tau) exp(s tau) dtau`` that a one-sided PSD of 1 per Hz
    over the band contributes (dissipative part; the whole positive axis gives 1/4). Broadcasts
    ``s`` [1/s] against the band edges [Hz].
    """
    s = np.asarray(s, complex)
    re = -np.maximum(np.abs(s.real), 1e-12 * np.abs(s) + 1e-300)
    u = re + 1j * s.imag
    two_pi = 2.0 * math.pi
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        upper = np.arctan(two_pi * np.asarray(f_high_hz, float) / u)
        lower = np.arctan(two_pi * np.asarray(f_low_hz, float) / u)
    return (-(upper - lower) / two_pi).real


@dataclass(frozen=True)
class _Bins:
    edges: np.ndarray

    @classmethod
    def log(cls, f_low_hz: float, f_high_hz: float, per_decade: int) -> _Bins:
        if not (0 < f_low_hz < f_high_hz) or per_decade < 1:
            raise ConfigError(f"frequency range: got {f_low_hz!r} to {f_high_hz!r} Hz with "
                              f"{per_decade!r} bins per decade, expected 0 < f_low < f_high")
        n = max(1, math.ceil(per_decade * math.log10(f_high_hz / f_low_hz)))
        return cls(np.geomspace(f_low_hz, f_high_hz, n + 1))

    @property
    def centers(self) -> np.ndarray:
        return np.sqrt(self.edges[:-1] * self.edges[1:])

    def weights(self, s) -> np.ndarray:
        """(n_bins, *s.shape): :func:`band_kernel` of every bin."""
        s = np.asarray(s, complex)
        lo = self.edges[:-1].reshape(-1, *([1] * s.ndim))
        hi = self.edges[1:].reshape(-1, *([1] * s.ndim))
        return band_kernel(s[None], lo, hi)


class _RotatingSystem:
    """The ideal trap in the rotating frame (scaled state): ``A'``, the noise terms, the eigenbasis."""

    def __init__(self, model, omega_rad_s: float, recoil: bool | None, phase_variance_rad2: float = 0.0):
        system = trapping_system(model, omega_rad_s)
        require_trapping(model, omega_rad_s)
        setup = model.setup
        if system.series.ellipticity != 0 or system.drive.rotation_modulated \
                or system.drive.power_modulated:
            raise ConfigError("noise: the coloured-noise prediction needs the ideal rotating saddle "
                              f"(beam.ellipticity = 0 and no modulation), got ellipticity "
                              f"{setup.beam.ellipticity:g} and {system.drive.description}; use white "
                              "levels (exact for any setup)")
        self.omega = float(omega_rad_s)
        self.modes = normal_modes(model, self.omega)
        self.scale = s = system.scale
        sim = s[None, :] / s[:, None]
        # at theta = 0 the rotating axes are the lab axes: the rotating-frame optical part is dJ(0),
        # here averaged over the phase jitter (noise_model.optical_part)
        zero = np.array(0.0)
        optical = optical_part(system.series, zero, phase_variance_rad2=phase_variance_rad2)
        quiet = np.asarray(model.rotating_frame_matrices(self.omega)[0])
        a = quiet + optical - system.series.optical(zero)
        self.a = a * sim
        self.m = {"relative_intensity": optical * sim,
                  "rotation_phase": optical_derivative(system.series, zero,
                                                       phase_variance_rad2=phase_variance_rad2) * sim}
        self.g = -(optical[:, :2]) / s[:, None]
        q = additive_diffusion(model, recoil)
        transverse = 0.5 * (q[3, 3] + q[4, 4])
        q[3, 3] = q[4, 4] = transverse  # recoil averaged over a turn
        self.q0 = q / (s[:, None] * s[None, :])
        self.lam, self.v = np.linalg.eig(self.a)
        self.v_inv = np.linalg.inv(self.v)
        eye = np.eye(6)
        self.l0 = np.kron(self.a, eye) + np.kron(eye, self.a)
        # without technical noise (the default reference state of the heating rates)
        self.l0_quiet = np.kron(quiet * sim, eye) + np.kron(eye, quiet * sim)
        self.big_v = np.kron(self.v, self.v)
        self.big_v_inv = np.kron(self.v_inv, self.v_inv)
        lam2 = (self.lam[:, None] + self.lam[None, :]).ravel()
        self.differences = lam2[:, None] - lam2[None, :]

    def l1_tilde(self, source: str) -> np.ndarray:
        mt = self.v_inv @ self.m[source] @ self.v
        eye = np.eye(6)
        return np.kron(mt, eye) + np.kron(eye, mt)

    def l2(self, source: str, weights: np.ndarray) -> np.ndarray:
        """Cumulant operator (36 x 36) for the kernel weights ``C^`` at :attr:`differences`."""
        lt = self.l1_tilde(source)
        return (self.big_v @ (lt @ (lt * weights)) @ self.big_v_inv).real

    def pointing_injection(self, weights_plus: np.ndarray, weights_minus: np.ndarray) -> np.ndarray:
        """``Y + Y^T`` (6 x 6) for one lab axis, ``C^(lambda_j +- i Omega)`` given per eigenvalue."""
        jm = np.array([[0.0, -1.0], [1.0, 0.0]])
        gg = {+1: self.g @ (np.eye(2) - 1j * jm) @ self.g.T, -1: self.g @ (np.eye(2) + 1j * jm) @ self.g.T}
        y = sum(0.5 * self.v @ np.diag(w) @ self.v_inv @ gg[sign]
                for sign, w in ((+1, weights_plus), (-1, weights_minus)))
        return (y + y.T).real

    def to_si(self, p_scaled: np.ndarray) -> np.ndarray:
        return p_scaled * (self.scale[:, None] * self.scale[None, :])

    def from_si(self, p_si: np.ndarray) -> np.ndarray:
        return p_si / (self.scale[:, None] * self.scale[None, :])


def _channel_spectra(spectra) -> dict:
    known = ("relative_intensity", "rotation_phase", "pointing_x", "pointing_y")
    out = {}
    for name, spectrum in dict(spectra).items():
        if name not in known:
            raise ConfigError(f"spectra: got channel {name!r}, expected one of {', '.join(known)}")
        if spectrum is not None:
            out[name] = spectrum
    return out


def _psd_values(spectrum, frequencies_hz: np.ndarray) -> np.ndarray:
    if callable(getattr(spectrum, "psd", None)):
        return np.asarray(spectrum.psd(frequencies_hz), float)
    if callable(spectrum):
        return np.asarray(spectrum(frequencies_hz), float) * np.ones_like(frequencies_hz)
    return np.full_like(frequencies_hz, float(spectrum))


def coloured_response(model, omega_rad_s: float, spectra, *, recoil: bool | None = None,
                      f_low_hz: float = 1.0, f_high_hz: float = 1e9, bins_per_decade: int = 200,
                      reference_covariance=None) -> NoiseResponse:
    """Stationary covariance, per-mode heating and mean-square stability with coloured technical noise.

    Second order in the noise (the cumulant expansion of the module docstring), for the ideal
    rotating saddle; the spectra are integrated over log-spaced bins between ``f_low_hz`` and
    ``f_high_hz`` (constant within a bin; frequencies below ``f_low_hz`` only shift the modes slowly).
    The phase noise's variance over the range, ``sigma^2``, averages the saddle over angle
    (:func:`~saddlectl.stability.noise_model.optical_part`); its fluctuations are first order
    in phi, valid for ``(2 sigma)^2 << 1``.

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Rotation rate [rad/s].
    spectra : mapping
        By channel (``relative_intensity``, ``rotation_phase``, ``pointing_x``, ``pointing_y``): an
        object with ``psd(f)`` (one-sided PSD per Hz, e.g. a
        :class:`~saddlectl.physics.technical_noise.Spectrum`), a callable, or a white level.
    recoil : bool, optional
        Include photon-recoil force noise (default: the setup's ``forces.photon_recoil``).
    f_low_hz, f_high_hz : float
        Frequency range of the spectra [Hz].
    bins_per_decade : int
        Resolution of the spectra.
    reference_covariance : ndarray (6, 6), optional
        Rotating-frame covariance [SI] for the heating rates (default: stationary without
        technical noise).

    Returns
    -------
    NoiseResponse
    """
    spectra = _channel_spectra(spectra)
    bins = _Bins.log(f_low_hz, f_high_hz, bins_per_decade)
    centers = bins.centers
    variance = 0.0
    if "rotation_phase" in spectra:
        variance = float(np.sum(_psd_values(spectra["rotation_phase"], centers) * np.diff(bins.edges)))
    rot = _RotatingSystem(model, omega_rad_s, recoil, variance)
    l2 = {}
    for source in MULTIPLICATIVE:
        if source in spectra:
            s_c = _psd_values(spectra[source], centers)
            weights = np.tensordot(s_c, bins.weights(rot.differences), axes=1)
            l2[source] = rot.l2(source, weights)
    d_point = np.zeros((6, 6))
    for axis in ("pointing_x", "pointing_y"):
        if axis in spectra:
            s_c = _psd_values(spectra[axis], centers)
            wp = np.tensordot(s_c, bins.weights(rot.lam + 1j * rot.omega), axes=1)
            wm = np.tensordot(s_c, bins.weights(rot.lam - 1j * rot.omega), axes=1)
            d_point += 0.5 * rot.pointing_injection(wp, wm)
    base = rot.l0
    p_ref = np.linalg.solve(rot.l0_quiet, -rot.q0.ravel()).reshape(6, 6)
    if reference_covariance is not None:
        p_ref = rot.from_si(np.asarray(reference_covariance, float))
    total = base + sum(l2.values(), np.zeros((36, 36)))
    growth_rot = float(np.max(np.linalg.eigvals(total).real))
    stable = growth_rot < 0
    modes = rot.modes
    if stable:
        cov = np.linalg.solve(total, -(rot.q0 + d_point).ravel()).reshape(6, 6)
        cov_rot = rot.to_si(0.5 * (cov + cov.T))
        occ = modes.occupations(cov_rot)
    else:
        cov_rot, occ = np.full((6, 6), np.nan), np.full(3, np.nan)
    rates = {"pointing": occupation_rates(modes, rot.to_si(d_point))}
    for source in MULTIPLICATIVE:
        inj = (l2[source] @ p_ref.ravel()).reshape(6, 6) if source in l2 else np.zeros((6, 6))
        rates[source] = occupation_rates(modes, rot.to_si(inj))
    return NoiseResponse(
        method=("coloured noise: second-order cumulant (spectra at the transition frequencies, "
                "damping-broadened; principal parts neglected), ideal trap, recoil turn-averaged"),
        omega_rad_s=rot.omega, modes=modes, ms_stable=stable, growth_rate_per_s=growth_rot,
        covariance_lab=_lab_average(cov_rot, rot.omega),
        covariance_rotating=cov_rot, occupations=occ,
        reference_occupations=modes.occupations(rot.to_si(p_ref)),
        covariance_lab_t0=frame_transform(0.0, rot.omega) @ cov_rot @ frame_transform(0.0, rot.omega).T,
        heating_rates_quanta_per_s=rates)


def _lab_average(cov_rot: np.ndarray, omega_rad_s: float) -> np.ndarray:
    """Lab-frame covariance averaged over a turn from a constant rotating-frame one."""
    thetas = np.linspace(0.0, math.pi, 64, endpoint=False)
    t = frame_transform(thetas, omega_rad_s)
    return (t @ cov_rot @ np.swapaxes(t, -1, -2)).mean(axis=0)


def heating_kernel(model, omega_rad_s: float, *, source: str, edges_hz, recoil: bool | None = None,
                   reference_covariance=None) -> np.ndarray:
    """Per-mode heating per unit PSD in each frequency band: ``dn_k/dt = sum_b S_b kernel[b, k]``.

    For a spectrum constant (``S_b``, one-sided per Hz) over each band ``[edges[b], edges[b+1]]``,
    the heating rate of mode k (second order, :func:`coloured_response`) is
    ``sum_b S_b kernel[b, k]`` [quanta/s]; a narrow band of level ``S`` around ``f`` heats at
    ``S kernel[b, k]``. ``source`` ``"pointing"`` is per transverse axis (one axis's spectrum).

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Rotation rate [rad/s].
    source : {"relative_intensity", "rotation_phase", "pointing"}
        The noise source.
    edges_hz : array of floats
        Increasing band edges [Hz].
    recoil, reference_covariance
        As for :func:`coloured_response`.

    Returns
    -------
    ndarray (n_bands, 3)
        [quanta/s per (unit/Hz)], unit 1, rad^2 or m^2.
    """
    if source not in SOURCES:
        raise ConfigError(f"source: got {source!r}, expected one of {', '.join(SOURCES)}")
    edges = np.asarray(edges_hz, float)
    if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0) or edges[0] < 0:
        raise ConfigError("edges_hz: expected increasing band edges >= 0 Hz")
    bins = _Bins(edges)
    rot = _RotatingSystem(model, omega_rad_s, recoil)
    p_ref = np.linalg.solve(rot.l0_quiet, -rot.q0.ravel())
    if reference_covariance is not None:
        p_ref = rot.from_si(np.asarray(reference_covariance, float)).ravel()
    out = np.empty((edges.size - 1, 3))
    if source == "pointing":
        wp = bins.weights(rot.lam + 1j * rot.omega)
        wm = bins.weights(rot.lam - 1j * rot.omega)
        for b in range(out.shape[0]):
            out[b] = occupation_rates(rot.modes, rot.to_si(0.5 * rot.pointing_injection(wp[b], wm[b])))
        return out
    lt = rot.l1_tilde(source)
    weights = bins.weights(rot.differences)
    right = rot.big_v_inv @ p_ref
    for b in range(out.shape[0]):
        inj = (rot.big_v @ (lt @ ((lt * weights[b]) @ right))).real.reshape(6, 6)
        out[b] = occupation_rates(rot.modes, rot.to_si(inj))
    return out


def band_ms_stability_limits(model, omega_rad_s: float, edges_hz, *, source: str,
                             recoil: bool | None = None) -> np.ndarray:
    """Mean-square stability limit [PSD unit] of noise confined to each band (second order).

    For a spectrum of level ``S`` on band ``b`` only, the second moments obey
    ``dP/dt = (L0 + S L2_b) P + ...`` (:func:`coloured_response`); the semigroup keeps covariances
    positive, so its dominant eigenvalue is real and crosses zero at ``S_b = 1 / mu_max``,
    ``mu_max`` the largest real eigenvalue of ``-L0^-1 L2_b`` (``inf`` if it has none > 0).

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Rotation rate [rad/s].
    edges_hz : array of floats
        Increasing band edges [Hz].
    source : {"relative_intensity", "rotation_phase"}
        The multiplicative source.
    recoil : bool, optional
        As for :func:`coloured_response` (it does not move the limit).

    Returns
    -------
    ndarray (n_bands,)
    """
    if source not in MULTIPLICATIVE:
        raise ConfigError(f"source: got {source!r}, expected one of {', '.join(MULTIPLICATIVE)}")
    rot = _RotatingSystem(model, omega_rad_s, recoil)
    bins = _Bins(np.asarray(edges_hz, float))
    weights = bins.weights(rot.differences)
    l0_inv = np.linalg.inv(rot.l0)
    out = np.full(weights.shape[0], np.inf)
    for b in range(weights.shape[0]):
        mu = np.linalg.eigvals(-l0_inv @ rot.l2(source, weights[b]))
        real = mu.real[(np.abs(mu.imag) <= 1e-9 * np.max(np.abs(mu)) + 1e-300) & (mu.real > 0)]
        if real.size:
            out[b] = 1.0 / float(np.max(real))
    return out


