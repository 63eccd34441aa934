"""Measured and model spectra of the detector channels: averaged periodograms and the lab-frame model PSD.

Conventions: lab axes x, y, z; every PSD is one-sided per Hz (position [m^2/Hz], detector
voltage [V^2/Hz]).

Measured side: the record's channels are cut into ``K`` non-overlapping segments, each gets a
rectangular-window DFT ``X_c`` and the cross-periodogram matrix ``P_cd = 2 X_c X_d^* / (fs n)``
averaged over the ``K`` segments (:func:`averaged_periodogram`). At a resolution ``df`` much
finer than the peaks' linewidths, the bins are independent and each average is ``W / K`` with
``W`` complex Wishart with ``K`` degrees of freedom and scale ``S(f)``, the cross-spectral matrix
of the channels: the Whittle likelihood of :mod:`saddlectl.calibration.fit`. The channels are
*not* independent of one another: the lab x and y motions of a rotating trap are coherent (a
squared coherence of 0.5 at the strongest peak of the shipped setup, 0.99 at the upper ones), so
fitting the auto-spectra alone as if they were independent counts the same information twice.

A rectangular window leaks: the expected periodogram is the PSD convolved with the Fejer kernel
``F(u) = sin^2(pi u n / fs) / (n fs sin^2(pi u / fs))`` of the segment (``n`` samples), whose tails
fall only as ``1 / u^2``; next to a peak a few bins wide this broadens the peak by a fraction of
order ``df / linewidth`` (a pressure biased by several per cent). The fit therefore compares the
periodogram with the model PSD convolved with that kernel
(:func:`windowed_position_psd_m2_per_hz`: :data:`OVERSAMPLE` model points per bin over
+-:data:`KERNEL_HALF_WIDTH` bins, the kernel normalised to one so that a white floor is unchanged).

Model side: the setup linearised at its equilibrium in the frame rotating at Omega, seen from the
lab through the harmonic transfer functions of :mod:`saddlectl.quantum.force_sensitivity`
(``T_k(f)``, four peaks at ``|Omega +- nu|`` per transverse mode), driven by the white gas, recoil
and backaction forces of :func:`~saddlectl.quantum.force_sensitivity.force_noise_sources` and by
the setup's beam-pointing noise (the only technical noise with a first-order effect at the
equilibrium: the intensity and rotation-phase noise scale or turn a force that vanishes there).
A pointing offset ``p`` shifts the optical force, ``F(r - p)``: in rotating components it enters
as the force ``-J' p'`` with ``J'`` the optical force Jacobian (``m`` times the
position block of the rotating-frame matrix at Omega = 0), ``p' = R^T p`` turning like a lab
force; a coloured input reaches f from ``f - k Omega / 2 pi`` with its own PSD there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from saddlectl.errors import ConfigError
from saddlectl.physics.technical_noise import technical_noise
from saddlectl.quantum.force_sensitivity import (
    HARMONICS,
    force_noise_sources,
    lab_harmonic_response,
)

__all__ = ["AXES", "KERNEL_HALF_WIDTH", "OVERSAMPLE", "Periodogram", "averaged_periodogram",
           "lab_peak_frequencies_hz", "position_csd_m2_per_hz", "position_psd_m2_per_hz",
           "rotating_mode_frequencies_rad_s", "windowed_position_csd_m2_per_hz",
           "windowed_position_psd_m2_per_hz"]

#: the detector channels, one per lab axis
AXES = ("x", "y", "z")
#: model points per periodogram bin in :func:`windowed_position_psd_m2_per_hz`
OVERSAMPLE = 4
#: bins on each side of a bin over which its window's leakage is summed
KERNEL_HALF_WIDTH = 48


@dataclass(frozen=True, eq=False)
class Periodogram:
    """Averaged periodogram of one record's channels.

    Attributes
    ----------
    frequency_hz : ndarray (n,)
        Bin frequencies [Hz] (multiples of ``1 / segment_s``).
    psd_V2_per_hz : dict of str to ndarray (n,)
        One-sided averaged periodogram by channel [V^2/Hz] (the diagonal of ``csd_V2_per_hz``).
    csd_V2_per_hz : ndarray (n, p, p), complex
        One-sided averaged cross-periodogram matrix of the ``p`` channels in the order of
        :attr:`channels` [V^2/Hz] (Hermitian per bin).
    n_segments : int
        Segments averaged (the degrees of freedom K of each bin).
    segment_s : float
        Segment length [s].
    sample_rate_hz : float
        Sampling rate of the record [Hz].
    source : str
        The record's name.
    """

    frequency_hz: np.ndarray
    csd_V2_per_hz: np.ndarray
    n_segments: int
    segment_s: float
    sample_rate_hz: float
    source: str
    channels: tuple

    @property
    def psd_V2_per_hz(self) -> dict:
        """One-sided averaged periodogram by channel [V^2/Hz] (the real diagonal of the matrix)."""
        return {c: self.csd_V2_per_hz[:, i, i].real for i, c in enumerate(self.channels)}

    @property
    def segment_samples(self) -> int:
        """Samples per segment."""
        return round(self.segment_s * self.sample_rate_hz)

    def with_csd(self, csd_V2_per_hz: np.ndarray) -> Periodogram:
        """The same bins with other values [V^2/Hz] (a bootstrap draw)."""
        return Periodogram(frequency_hz=self.frequency_hz, csd_V2_per_hz=csd_V2_per_hz,
                           n_segments=self.n_segments, segment_s=self.segment_s,
                           sample_rate_hz=self.sample_rate_hz, source=self.source,
                           channels=self.channels)

    def restricted(self, keep: np.ndarray) -> Periodogram:
        """The bins where ``keep`` (boolean (n,)) is true."""
        return Periodogram(frequency_hz=self.frequency_hz[keep], csd_V2_per_hz=self.csd_V2_per_hz[keep],
                           n_segments=self.n_segments, segment_s=self.segment_s,
                           sample_rate_hz=self.sample_rate_hz, source=self.source,
                           channels=self.channels)


def averaged_periodogram(record, *, segment_samples: int) -> Periodogram:
    """One-sided rectangular-window cross-periodogram matrix averaged over non-overlapping segments.

    Parameters
    ----------
    record : saddlectl.io.detector_data.DetectorRecord
        The measured channels [V] and their sample rate [Hz].
    segment_samples : int
        Samples per segment (the resolution is ``sample_rate_hz / segment_samples`` [Hz]); the
        samples after the last whole segment are dropped.

    Returns
    -------
    Periodogram
    """
    n = int(segment_samples)
    k = record.n_samples // n
    if n < 16 or k < 1:
        raise ConfigError(f"{record.source}: segment of {n} samples, expected at least 16 and at "
                          f"most the record's {record.n_samples}")
    fs = record.sample_rate_hz
    channels = tuple(c for c in AXES if c in record.channels)
    dft = []
    for name in channels:
        segs = record.channels[name][:k * n].reshape(k, n)
        dft.append(np.fft.rfft(segs - segs.mean(axis=1, keepdims=True), axis=1))
    dft = np.stack(dft, axis=-1)  # (k, bins, p)
    csd = np.einsum("kfi,kfj->fij", dft, dft.conj()) / (k * fs * n)
    csd[1:] *= 2.0
    if n % 2 == 0:
        csd[-1] /= 2.0
    return Periodogram(frequency_hz=np.fft.rfftfreq(n, 1.0 / fs), csd_V2_per_hz=csd,
                       n_segments=k, segment_s=n / fs, sample_rate_hz=fs, source=record.source,
                       channels=channels)


def rotating_mode_frequencies_rad_s(model, omega_rad_s: float) -> np.ndarray:
    """Rotating-frame mode frequencies nu [rad/s] (3, ascending): |Im| of the rotating-frame eigenvalues."""
    a, _ = model.rotating_frame_matrices(omega_rad_s)
    nu = np.sort(np.abs(np.linalg.eigvals(np.asarray(a, float)).imag))
    return nu[1::2]


def lab_peak_frequencies_hz(model, omega_rad_s: float) -> dict:
    """Lab-frame peak frequencies [Hz] by axis: ``|Omega +- nu|`` of the transverse modes on x and y,
    ``nu`` of every mode on z (only the axial one is strong there).

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Rotation rate Omega [rad/s].
    """
    nu = rotating_mode_frequencies_rad_s(model, omega_rad_s)
    transverse = np.unique(np.abs(np.concatenate([omega_rad_s - nu, omega_rad_s + nu])))
    return {"x": transverse / (2 * np.pi), "y": transverse / (2 * np.pi), "z": nu / (2 * np.pi)}


def _pointing_csd(model, response_gain: np.ndarray, freqs: np.ndarray,
                  omega_rad_s: float) -> np.ndarray:
    """Lab position cross-spectral matrix (n, 3, 3) [m^2/Hz] from the setup's pointing noise
    (lab x and y independent) through ``T_k`` (m per m)."""
    spectra = technical_noise(model.setup).spectra
    out = np.zeros((freqs.size, 3, 3), complex)
    for j, axis in enumerate(AXES[:2]):
        spectrum = spectra.get(f"pointing_{axis}")
        if spectrum is None:
            continue
        for k_index, k in enumerate(HARMONICS):
            s_in = spectrum.psd(np.abs(freqs - k * omega_rad_s / (2 * np.pi)))
            t = response_gain[:, k_index, :, j]
            out += t[:, :, None] * t[:, None, :].conj() * s_in[:, None, None]
    return out


def position_csd_m2_per_hz(model, omega_rad_s: float, frequency_hz) -> np.ndarray:
    """Time-averaged lab cross-spectral matrix of the position of the free trap at its equilibrium.

    ``S_ij(f) = sum_k T_k,il(f) S_l T_k,jl(f)^*`` over the harmonics ``k`` of the lab response
    and the independent white force inputs ``l`` (plus the pointing noise, module docstring): the
    inputs reaching f from different ``f - k Omega / 2 pi`` are uncorrelated, so the time average
    keeps one term per harmonic. Averaged over the rotation the matrix is invariant under lab
    rotations about z (a rotation by alpha is a time shift by alpha / Omega): ``S_xx = S_yy`` and
    ``S_xy`` is imaginary, the sense of rotation; z is incoherent with x and y at first order.

    Parameters
    ----------
    model : TrapModel
        The setup (a rigidly rotating focus).
    omega_rad_s : float
        Rotation rate Omega [rad/s], above Omega_c.
    frequency_hz : array_like (n,)
        Lab frequencies [Hz], > 0.

    Returns
    -------
    ndarray (n, 3, 3), complex
        One-sided cross-spectral matrix of the lab position x, y, z [m^2/Hz] (Hermitian, the
        convention of ``2 X_i X_j^* / (fs n)`` with ``X = rfft(x)``), without imprecision.
    """
    freqs = np.atleast_1d(np.asarray(frequency_hz, float))
    a, b = (np.asarray(v, float) for v in model.rotating_frame_matrices(omega_rad_s))
    c = np.hstack([np.eye(3), np.zeros((3, 3))])
    force = lab_harmonic_response(a, b, c, omega_rad_s=omega_rad_s, frequency_hz=freqs)
    # sum over harmonics k and inputs l of T_k,il S_l T_k,jl^*, as one matrix product
    amp = force.gain * np.sqrt(force_noise_sources(model).force_N2_per_hz)
    amp = amp.transpose(0, 2, 1, 3).reshape(freqs.size, 3, -1)
    csd = amp @ amp.conj().transpose(0, 2, 1)
    if model.setup.noise.pointing is not None:
        # optical force Jacobian J' in rotating components: the position block of A at Omega = 0
        jac = model.mass_kg * np.asarray(model.rotating_frame_matrices(0.0)[0], float)[3:6, 0:3]
        pointing = lab_harmonic_response(a, -b @ jac, c, omega_rad_s=omega_rad_s, frequency_hz=freqs)
        csd = csd + _pointing_csd(model, pointing.gain, freqs, omega_rad_s)
    return csd


def position_psd_m2_per_hz(model, omega_rad_s: float, frequency_hz) -> np.ndarray:
    """Time-averaged lab position PSD of the free trap at its equilibrium (module docstring).

    Parameters
    ----------
    model : TrapModel
        The setup (a rigidly rotating focus); its gas, recoil (``forces.photon_recoil``; the
        detected and undetected parts alike) and beam pointing drive the particle.
    omega_rad_s : float
        Rotation rate Omega [rad/s], above Omega_c.
    frequency_hz : array_like (n,)
        Lab frequencies [Hz], > 0.

    Returns
    -------
    ndarray (n, 3)
        One-sided PSD of the lab position x, y, z [m^2/Hz], without detector imprecision.
    """
    return np.einsum("nii->ni", position_csd_m2_per_hz(model, omega_rad_s, frequency_hz)).real


def _fejer_weights(n: int, fs: float) -> np.ndarray:
    """Fejer kernel of an n-sample segment at ``OVERSAMPLE`` points per bin over
    +-``KERNEL_HALF_WIDTH`` bins, as quadrature weights summing to one."""
    m, half = OVERSAMPLE, KERNEL_HALF_WIDTH
    x = np.pi * np.arange(-half * m, half * m + 1) / (m * n)  # pi u / fs
    w = np.ones_like(x) * n
    nz = x != 0
    w[nz] = np.sin(n * x[nz]) ** 2 / (n * np.sin(x[nz]) ** 2)
    return w / w.sum()


def windowed_position_csd_m2_per_hz(model, omega_rad_s: float, frequency_hz, *,
                                    segment_samples: int, sample_rate_hz: float) -> np.ndarray:
    """Expected rectangular-window cross-periodogram matrix of the lab position at uniform bins.

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Rotation rate Omega [rad/s].
    frequency_hz : array_like (n_bins,)
        Consecutive bins ``f_0 + k fs / n`` [Hz].
    segment_samples : int
        Samples n per segment.
    sample_rate_hz : float
        Sampling rate fs [Hz].

    Returns
    -------
    ndarray (n_bins, 3, 3), complex
        :func:`position_csd_m2_per_hz` [m^2/Hz] convolved element by element with the segment's
        Fejer kernel (module docstring).
    """
    freqs = np.atleast_1d(np.asarray(frequency_hz, float))
    m, half = OVERSAMPLE, KERNEL_HALF_WIDTH
    df = sample_rate_hz / segment_samples
    fine = freqs[0] + (np.arange((freqs.size - 1 + 2 * half) * m + 1) - half * m) * (df / m)
    csd = position_csd_m2_per_hz(model, omega_rad_s, np.abs(fine))
    w = _fejer_weights(int(segment_samples), float(sample_rate_hz))
    # the real and imaginary parts of the nine elements convolved at once (the kernel is real)
    parts = np.ascontiguousarray(csd).view(float).reshape(fine.size, 18)
    out = signal.fftconvolve(parts, w[:, None], mode="valid", axes=0)[::m]
    return np.ascontiguousarray(out).view(complex).reshape(freqs.size, 3, 3)


def windowed_position_psd_m2_per_hz(model, omega_rad_s: float, frequency_hz, *,
                                    segment_samples: int, sample_rate_hz: float) -> np.ndarray:
    """Expected rectangular-window periodogram of the lab position at uniformly spaced bins.

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Rotation rate Omega [rad/s].
    frequency_hz : array_like (n_bins,)
        Consecutive bins ``f_0 + k fs / n`` [Hz].
    segment_samples : int
        Samples n per segment.
    sample_rate_hz : float
        Sampling rate fs [Hz].

    Returns
    -------
    ndarray (n_bins, 3)
        One-sided PSD [m^2/Hz] convolved with the segment's Fejer kernel (module docstring).
    """
    csd = windowed_position_csd_m2_per_hz(model, omega_rad_s, frequency_hz,
                                          segment_samples=segment_samples,
                                          sample_rate_hz=sample_rate_hz)
    return np.einsum("nii->ni", csd).real
