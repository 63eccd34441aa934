"""The lock-in estimate of a force tone: its exact noise and the statistics of simulated outputs.

For the Hann lock-in of :class:`~saddlectl.control.tone_injection.ToneInjection` the tone gives
``E Z = H_0(f0) F0``; the noise of a stationary measured position of time-averaged one-sided PSD
S_y gives exactly

    E |Z - E Z|^2 = 2 / (sum w)^2  int S_y(f) |W(f - f0)|^2 df,     W(f) = sum_k w_k e^{-i 2 pi f t_k},

(:func:`lockin_noise_variance`), which for S_y flat over the window's width is
``2 S_y(f0) ENBW / T`` (T the segment, ENBW = 1.5 for Hann). :func:`lockin_statistics` compares
simulated outputs with both (:class:`LockinCheck`, each ratio with its 1-sigma error).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from saddlectl.control.tone_injection import hann_window
from saddlectl.errors import SolverError

__all__ = ["WINDOW_PADDING", "WINDOW_SPAN_BINS", "LockinCheck", "lockin_noise_variance",
           "lockin_statistics"]

#: half-width of the frequency band of the exact lock-in noise integral, in bins 1/T
WINDOW_SPAN_BINS = 4
#: zero padding of the window's spectrum in that integral
WINDOW_PADDING = 16


def lockin_noise_variance(psd_m2_per_hz, frequency_hz: float, *, sample_dt_s: float,
                          n_samples: int) -> tuple[float, float]:
    """Predicted ``E|Z - E Z|^2`` [m^2] of the Hann lock-in (module docstring): exact and flat.

    Parameters
    ----------
    psd_m2_per_hz : callable
        ``f [Hz] -> S_y(f)``, the time-averaged one-sided PSD of the measured position [m^2/Hz].
    frequency_hz : float
        Lock-in frequency f0 [Hz].
    sample_dt_s : float
        Sample period h [s].
    n_samples : int
        Samples per segment N (T = N h).

    Returns
    -------
    (float, float)
        The window-weighted integral over ``f0 +- 4 / T`` (the rest of the window's weight at
        S_y(f0)), and the flat-spectrum value ``2 S_y(f0) ENBW / T``.
    """
    w = hann_window(n_samples)
    n_fft = WINDOW_PADDING * n_samples
    spectrum = np.abs(np.fft.fft(w, n_fft)) ** 2
    df = 1.0 / (n_fft * sample_dt_s)
    j = np.arange(-WINDOW_SPAN_BINS * WINDOW_PADDING, WINDOW_SPAN_BINS * WINDOW_PADDING + 1)
    weights = spectrum[j % n_fft] * df
    s_band = np.asarray(psd_m2_per_hz(frequency_hz + j * df), float)
    s0 = float(np.asarray(psd_m2_per_hz(np.array([frequency_hz])), float)[0])
    total_weight = np.sum(w**2) / sample_dt_s  # Parseval over one period of the DTFT
    scale = 2.0 / np.sum(w) ** 2
    exact = scale * (np.sum(weights * s_band) + s0 * (total_weight - np.sum(weights)))
    return float(exact), float(scale * s0 * total_weight)


@dataclass(frozen=True)
class LockinCheck:
    """Lock-in outputs against their prediction, each ratio with its 1-sigma statistical error.

    Attributes
    ----------
    amplitude_ratio, amplitude_ratio_sigma : float
        ``|mean Z| / |H_0 F0|`` (sigma from the spread of Z, per quadrature).
    phase_error_rad : float
        ``arg(mean Z / (H_0 F0))`` [rad] (its sigma is ``amplitude_ratio_sigma`` in rad).
    noise_ratio, noise_ratio_sigma : float
        Sample variance of Z over the predicted ``E|Z - E Z|^2``.
    snr_measured, snr_predicted : float
        ``|mean Z|^2 / var Z`` and ``|H_0 F0|^2 / E|Z - E Z|^2`` (one segment).
    snr_ratio, snr_ratio_sigma : float
        Their ratio.
    n_estimates : int
        Number of (particle, segment) outputs used.
    """

    amplitude_ratio: float
    amplitude_ratio_sigma: float
    phase_error_rad: float
    noise_ratio: float
    noise_ratio_sigma: float
    snr_measured: float
    snr_predicted: float
    snr_ratio: float
    snr_ratio_sigma: float
    n_estimates: int


def lockin_statistics(z, expected: complex, variance_m2: float) -> LockinCheck:
    """Compare lock-in outputs Z [m] with the predicted mean [m] and noise variance [m^2].

    Non-finite outputs (escaped particles) are left out.
    """
    z = np.asarray(z, complex).ravel()
    z = z[np.isfinite(z)]
    n = z.size
    if n < 2:
        raise SolverError("lock-in check: fewer than two finite outputs (particles escaped?)")
    mean = complex(np.mean(z))
    var = float(np.sum(np.abs(z - mean) ** 2) / (n - 1))
    amp = abs(mean) / abs(expected)
    amp_sigma = float(np.sqrt(var / (2 * n)) / abs(expected))
    noise = var / variance_m2
    noise_sigma = noise / np.sqrt(n - 1)  # |Z|^2 of a complex Gaussian: exponential
    snr_pred = abs(expected) ** 2 / variance_m2
    snr = abs(mean) ** 2 / var
    ratio = snr / snr_pred
    return LockinCheck(amplitude_ratio=amp, amplitude_ratio_sigma=amp_sigma,
                       phase_error_rad=float(np.angle(mean / expected)), noise_ratio=noise,
                       noise_ratio_sigma=float(noise_sigma), snr_measured=snr,
                       snr_predicted=snr_pred, snr_ratio=ratio,
                       snr_ratio_sigma=float(ratio * np.hypot(2 * amp_sigma / amp,
                                                              noise_sigma / noise)),
                       n_estimates=int(n))
