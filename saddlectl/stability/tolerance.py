"""How much laser noise the trap tolerates: white and narrow-band tolerances per source.

For a rate Omega and a reference state, the tolerance of a noise source is the largest one-sided
PSD level whose heating keeps every normal mode below a target rate [quanta/s] and, for the
multiplicative sources (relative intensity, rotation phase), below the mean-square stability
limit. Heating is linear in the level, so one response at unit level gives every mode's tolerance.

* :func:`white_tolerances`: white noise, exact periodic results
  (:func:`~saddlectl.stability.noise_response.white_response`,
  :func:`~saddlectl.stability.noise_response.ms_stability_limit`);
* :func:`band_tolerances`: noise confined to one band of a grid, second-order result of the ideal
  trap (:func:`~saddlectl.stability.coloured_noise.heating_kernel`,
  :func:`~saddlectl.stability.coloured_noise.band_ms_stability_limits`).

Levels are one-sided PSDs: relative intensity [1/Hz], rotation phase [rad^2/Hz], pointing [m^2/Hz
per transverse axis, both axes noisy].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from saddlectl.quantum.normal_modes import MODE_NAMES
from saddlectl.stability import coloured_noise as cn
from saddlectl.stability import noise_model as nm
from saddlectl.stability import noise_response as nr

__all__ = ["BandTolerance", "WhiteTolerance", "band_tolerances", "white_tolerances"]


@dataclass(frozen=True)
class WhiteTolerance:
    """The white-noise tolerance of one source (see :func:`white_tolerances`).

    Attributes
    ----------
    heating_per_unit_psd : numpy.ndarray
        (3,) heating rate of each normal mode [quanta/s] per unit one-sided PSD.
    per_mode : numpy.ndarray
        (3,) level at which each mode heats at the target rate (inf where the source does not heat it).
    ms_limit : float
        Mean-square stability limit of the level (inf for an additive source).
    tolerance : float
        The smallest of ``per_mode`` and ``ms_limit``.
    limited_by : str
        The normal mode that sets the tolerance, or ``"mean-square stability"``.
    """

    heating_per_unit_psd: np.ndarray
    per_mode: np.ndarray
    ms_limit: float
    tolerance: float
    limited_by: str


def white_tolerances(model, omega_rad_s: float, *, target_quanta_per_s: float,
                     reference_covariance=None) -> dict[str, WhiteTolerance]:
    """White-noise tolerance of every source (:data:`~saddlectl.stability.noise_model.SOURCES`).

    Parameters
    ----------
    model : TrapModel
        The setup.
    omega_rad_s : float
        Rotation rate [rad/s].
    target_quanta_per_s : float
        Largest accepted heating rate of any mode [quanta/s].
    reference_covariance : numpy.ndarray, optional
        (6, 6) rotating-frame covariance at which the heating is evaluated (default: the stationary
        state without technical noise); multiplicative noise heats in proportion to its energy.

    Returns
    -------
    dict of str to WhiteTolerance
    """
    out = {}
    for source in nm.SOURCES:
        unit = nr.white_response(model, omega_rad_s, nm.NoiseLevels.only(source, 1.0),
                                 reference_covariance=reference_covariance)
        per_unit = unit.heating_rates_quanta_per_s[source]  # linear in the level
        with np.errstate(divide="ignore"):
            per_mode = np.where(per_unit > 0, target_quanta_per_s / per_unit, np.inf)
        limit = (nr.ms_stability_limit(model, omega_rad_s, source=source) if source in nm.MULTIPLICATIVE
                 else math.inf)
        out[source] = WhiteTolerance(per_unit, per_mode, limit, float(min(np.min(per_mode), limit)),
                                     MODE_NAMES[int(np.argmin(per_mode))] if np.min(per_mode) <= limit
                                     else "mean-square stability")
    return out


@dataclass(frozen=True)
class BandTolerance:
    """The narrow-band tolerance of one source (see :func:`band_tolerances`).

    Attributes
    ----------
    kernel : numpy.ndarray
        (n_bands, 3) heating rate of each mode [quanta/s] per unit PSD in each band.
    per_mode : numpy.ndarray
        (n_bands, 3) level in the band at which each mode heats at the target rate (inf: not heated).
    ms_limit : numpy.ndarray
        (n_bands,) mean-square stability limit of the band's level (inf for an additive source).
    """

    kernel: np.ndarray
    per_mode: np.ndarray
    ms_limit: np.ndarray


def band_tolerances(model, omega_rad_s: float, edges_hz: np.ndarray, *, target_quanta_per_s: float,
                    reference_covariance=None) -> dict[str, BandTolerance]:
    """Narrow-band tolerance of every source in each band of ``edges_hz`` (ideal trap).

    Parameters
    ----------
    model : TrapModel
        The setup (no ellipticity, no modulation).
    omega_rad_s : float
        Rotation rate [rad/s].
    edges_hz : numpy.ndarray
        (n_bands + 1,) band edges [Hz], increasing.
    target_quanta_per_s : float
        Largest accepted heating rate of any mode [quanta/s].
    reference_covariance : numpy.ndarray, optional
        As for :func:`white_tolerances`.

    Returns
    -------
    dict of str to BandTolerance
    """
    out = {}
    for source in nm.SOURCES:
        kernel = cn.heating_kernel(model, omega_rad_s, source=source, edges_hz=edges_hz,
                                   reference_covariance=reference_covariance)
        # a mode the source does not reach (axial for phase and pointing) gets rounding only
        kernel = np.where(kernel > 1e-12 * np.max(kernel), kernel, 0.0)
        with np.errstate(divide="ignore"):
            per_mode = np.where(kernel > 0, target_quanta_per_s / kernel, np.inf)
        if source == "pointing":
            # both transverse axes noisy, as for the white tolerance
            per_mode = per_mode / 2.0
        out[source] = BandTolerance(kernel, per_mode, (
            cn.band_ms_stability_limits(model, omega_rad_s, edges_hz, source=source)
            if source in nm.MULTIPLICATIVE else np.full(edges_hz.size - 1, np.inf)))
    return out
