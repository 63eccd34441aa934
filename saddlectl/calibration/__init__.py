"""Calibration: fit the setup's model to measured detector signals (``saddlectl fit``).

:func:`~saddlectl.calibration.fit.fit_records` fits free setup values, detector gains [V/m] and
imprecision floors [V^2/Hz] to averaged periodograms of measured records by maximum likelihood
(Whittle), with standard errors, degenerate combinations and a per-band goodness of fit. The
model is the setup linearised at its equilibrium, seen from the lab through the harmonic transfer
functions of :mod:`saddlectl.quantum.force_sensitivity`. Records are read by
:mod:`saddlectl.io.detector_data`. No simulator module is imported here.
"""

from saddlectl.calibration.fit import MIN_SEGMENTS, CalibrationFit, Estimate, GainMatrix, fit_records
from saddlectl.calibration.parameters import DEFAULT_FREE_KEYS
from saddlectl.calibration.spectra import (
    averaged_periodogram,
    lab_peak_frequencies_hz,
    position_psd_m2_per_hz,
)

__all__ = ["DEFAULT_FREE_KEYS", "MIN_SEGMENTS", "CalibrationFit", "Estimate", "GainMatrix",
           "averaged_periodogram", "fit_records", "lab_peak_frequencies_hz", "position_psd_m2_per_hz"]
