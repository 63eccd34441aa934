"""Technical noise of a setup (``noise:`` section): its spectra and the random processes that realise them.

Three sources, each optional: the relative intensity noise dP/P of the laser, the phase noise of the
rotation angle theta and the transverse pointing of the beam (independently along lab x and y). Each
is a one-sided PSD per Hz (:class:`Spectrum`): relative intensity [1/Hz], phase [rad^2/Hz],
position [m^2/Hz] per axis; white noise of one-sided PSD S has the delta-correlation S/2.

The simulator draws them as a :class:`ProcessModel`, a white part plus Ornstein–Uhlenbeck
(Lorentzian) and damped-resonance components fitted to the spectrum over the band a run resolves
(:func:`process_model`), and the theory code uses the same model's correlation function
(:meth:`ProcessModel.laplace_correlation`). Values are piecewise constant over one integrator step
(:class:`NoiseGenerator`). The processes live in :mod:`saddlectl.physics.noise_processes` and are
re-exported here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from saddlectl.errors import ConfigError
from saddlectl.physics.noise_processes import (
    CHANNELS,
    NoiseGenerator,
    ProcessModel,
    check_frequencies,
    process_model,
    relative_psd_error,
)

__all__ = ["CHANNELS", "CHANNEL_PSD_UNITS", "NoiseGenerator", "ProcessModel", "Spectrum", "TechnicalNoise",
           "process_model", "spectrum_from_config", "technical_noise"]

#: SI unit of each channel's PSD
CHANNEL_PSD_UNITS = {"rotation_phase": "rad^2/Hz", "relative_intensity": "1/Hz", "pointing_x": "m^2/Hz",
                     "pointing_y": "m^2/Hz"}


def _power_integral(s_c: float, c: float, d: float, beta: float) -> float:
    """Integral of s_c (f / c)^beta over [c, d], 0 < c <= d <= inf."""
    if d <= c or s_c == 0:
        return 0.0
    if math.isinf(d):
        return math.inf if beta >= -1 else s_c * c / (-beta - 1)
    log_ratio = math.log(d / c)
    x = (beta + 1) * log_ratio
    return s_c * c * (log_ratio if abs(x) < 1e-12 else math.expm1(x) / (beta + 1))


@dataclass(frozen=True, eq=False)
class Spectrum:
    """One-sided PSD S(f) [unit/Hz] of one technical-noise source, f >= 0.

    A power law ``S(f) = level (f / reference_frequency_hz)^exponent`` (white for exponent 0) or a
    table interpolated linearly in log f - log S between rows (linearly in f on an interval that
    ends on a zero row) and zero outside its rows; zero outside ``band_hz`` if given (band edges
    included).

    Attributes
    ----------
    unit : str
        SI unit of the PSD, e.g. ``"1/Hz"``, ``"rad^2/Hz"``, ``"m^2/Hz"``.
    level : float or None
        Power-law level at the reference frequency [unit/Hz]; None for a table.
    exponent : float
        Power-law exponent (0 for a table).
    reference_frequency_hz : float
        Frequency at which a power law equals ``level`` [Hz].
    band_hz : tuple of float or None
        (f_low, f_high) [Hz] outside which S = 0.
    table_frequency_hz, table_psd : numpy.ndarray or None
        Rows of a table: strictly increasing frequencies [Hz] and PSD values [unit/Hz].
    """

    unit: str
    level: float | None = None
    exponent: float = 0.0
    reference_frequency_hz: float = 1.0
    band_hz: tuple[float, float] | None = None
    table_frequency_hz: np.ndarray | None = None
    table_psd: np.ndarray | None = None

    def __post_init__(self):
        if (self.level is None) == (self.table_frequency_hz is None):
            raise ConfigError("Spectrum: give exactly one of level or table_frequency_hz/table_psd")
        if self.level is not None and not (math.isfinite(self.level) and self.level >= 0
                                           and math.isfinite(self.exponent)
                                           and self.reference_frequency_hz > 0):
            raise ConfigError(f"Spectrum: expected a finite level >= 0, a finite exponent and a "
                             f"reference frequency > 0 Hz, got {self.level!r}, {self.exponent!r}, "
                             f"{self.reference_frequency_hz!r}")
        if self.band_hz is not None and not 0 <= self.band_hz[0] < self.band_hz[1]:
            raise ConfigError(f"Spectrum: expected band_hz (f_low, f_high) with 0 <= f_low < f_high, got "
                             f"{self.band_hz!r}")
        if self.table_frequency_hz is not None:
            f = np.array(self.table_frequency_hz, dtype=float)
            s = np.array(self.table_psd, dtype=float)
            if f.ndim != 1 or f.shape != s.shape or f.size < 2 or np.any(np.diff(f) <= 0) or f[0] <= 0 \
                    or np.any(~(s >= 0)) or not np.all(np.isfinite(s)):
                raise ConfigError("Spectrum: expected a table of >= 2 rows with strictly increasing "
                                 "frequencies > 0 Hz and finite PSD values >= 0")
            f.setflags(write=False)
            s.setflags(write=False)
            object.__setattr__(self, "table_frequency_hz", f)
            object.__setattr__(self, "table_psd", s)

    @property
    def is_table(self) -> bool:
        """Whether the spectrum is a table (otherwise a power law)."""
        return self.table_frequency_hz is not None

    @property
    def support_hz(self) -> tuple[float, float]:
        """Frequency range (low, high) [Hz] outside which S = 0 (``high`` may be inf)."""
        low, high = (0.0, math.inf) if not self.is_table else (float(self.table_frequency_hz[0]),
                                                               float(self.table_frequency_hz[-1]))
        if self.band_hz is not None:
            low, high = max(low, self.band_hz[0]), min(high, self.band_hz[1])
        return low, high

    def _table_slopes(self) -> np.ndarray:
        f, s = self.table_frequency_hz, self.table_psd
        with np.errstate(divide="ignore", invalid="ignore"):
            beta = np.diff(np.log(s)) / np.diff(np.log(f))
        beta[(s[:-1] == 0) | (s[1:] == 0)] = np.nan  # linear in f on these intervals
        return beta

    def _unbanded(self, f: np.ndarray) -> np.ndarray:
        if not self.is_table:
            if self.exponent == 0 or self.level == 0:
                return np.full(f.shape, self.level)
            with np.errstate(divide="ignore"):
                return self.level * (f / self.reference_frequency_hz) ** self.exponent
        tf, ts = self.table_frequency_hz, self.table_psd
        i = np.clip(np.searchsorted(tf, f, side="right") - 1, 0, tf.size - 2)
        f0, f1, s0, s1 = tf[i], tf[i + 1], ts[i], ts[i + 1]
        beta = self._table_slopes()[i]
        with np.errstate(divide="ignore", invalid="ignore"):
            loglog = s0 * (f / f0) ** beta
            linear = s0 + (s1 - s0) * (f - f0) / (f1 - f0)
        value = np.where(np.isnan(beta), linear, loglog)
        return np.where((f >= tf[0]) & (f <= tf[-1]), value, 0.0)

    def psd(self, frequency_hz) -> np.ndarray:
        """One-sided PSD [unit/Hz] at ``frequency_hz`` [Hz] (any shape, >= 0); 0 outside band and table.

        A power law with a negative exponent is infinite at f = 0.
        """
        f = check_frequencies(frequency_hz)
        value = self._unbanded(f)
        if self.band_hz is not None:
            value = np.where((f >= self.band_hz[0]) & (f <= self.band_hz[1]), value, 0.0)
        return value

    def band_power(self, f_low_hz: float, f_high_hz: float) -> float:
        """Integral of the PSD over [f_low_hz, f_high_hz] [unit]: the variance in that band.

        Exact (closed form per power-law piece). ``f_high_hz`` may be inf; the result is inf where
        the integral diverges (a power law with exponent <= -1 from 0 Hz, >= -1 to infinity).
        """
        f_low_hz, f_high_hz = float(f_low_hz), float(f_high_hz)
        if not (0 <= f_low_hz <= f_high_hz) or math.isnan(f_high_hz):
            raise ConfigError(f"band_power: expected 0 <= f_low_hz <= f_high_hz, got [{f_low_hz:g}, "
                             f"{f_high_hz:g}] Hz")
        low, high = self.support_hz
        a, b = max(f_low_hz, low), min(f_high_hz, high)
        if b <= a:
            return 0.0
        if not self.is_table:
            if not self.level:
                return 0.0
            if a == 0:
                if self.exponent <= -1:
                    return math.inf
                if math.isinf(b):
                    return math.inf
                return float(self._unbanded(np.array(b))) * b / (self.exponent + 1)
            return _power_integral(float(self._unbanded(np.array(a))), a, b, self.exponent)
        tf = self.table_frequency_hz
        beta = self._table_slopes()
        total = 0.0
        for i in range(tf.size - 1):
            c, d = max(a, tf[i]), min(b, tf[i + 1])
            if d <= c:
                continue
            s_c, s_d = (float(v) for v in self._unbanded(np.array([c, d])))
            total += (0.5 * (s_c + s_d) * (d - c) if np.isnan(beta[i])
                      else _power_integral(s_c, c, d, float(beta[i])))
        return total

    @property
    def description(self) -> str:
        """One line describing the spectrum, with units."""
        if self.is_table:
            tf, ts = self.table_frequency_hz, self.table_psd
            text = (f"table of {tf.size} rows, {tf[0]:.4g} to {tf[-1]:.4g} Hz, PSD {ts.min():.3g} to "
                    f"{ts.max():.3g} {self.unit} (log-log interpolated, 0 outside)")
        elif self.exponent == 0:
            text = f"white, {self.level:.4g} {self.unit}"
        else:
            text = (f"{self.level:.4g} {self.unit} x (f / {self.reference_frequency_hz:.4g} Hz)^"
                    f"{self.exponent:g}")
        if self.band_hz is not None:
            text += f", 0 outside [{self.band_hz[0]:.4g}, {self.band_hz[1]:.4g}] Hz"
        return text


def spectrum_from_config(section) -> Spectrum | None:
    """The :class:`Spectrum` of one validated ``noise`` section (None for an absent section).

    Parameters
    ----------
    section : saddlectl.config.schema.NoiseSpectrum or None
        E.g. ``setup.noise.relative_intensity``; its values are SI.
    """
    if section is None:
        return None
    band = None if section.band is None else (float(section.band[0]), float(section.band[1]))
    if section.table is not None:
        rows = np.array(section.table, dtype=float)
        return Spectrum(unit=section.psd_unit, band_hz=band, table_frequency_hz=rows[:, 0],
                        table_psd=rows[:, 1])
    return Spectrum(unit=section.psd_unit, level=float(section.psd), exponent=float(section.exponent),
                    reference_frequency_hz=float(section.reference_frequency), band_hz=band)


@dataclass(frozen=True, eq=False)
class TechnicalNoise:
    """The technical-noise channels of a setup (:func:`technical_noise`).

    Attributes
    ----------
    spectra : dict of str to Spectrum
        One-sided PSD by channel name (:data:`CHANNELS`; pointing gives ``pointing_x`` and/or
        ``pointing_y``, the same spectrum per axis); absent channels are missing.
    """

    spectra: dict[str, Spectrum]
    _models: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def active(self) -> bool:
        """Whether any channel is present."""
        return bool(self.spectra)

    def process_models(self, *, dt_s: float, duration_s: float) -> dict[str, ProcessModel]:
        """The process model of each present channel for a run of ``duration_s`` [s] in steps of ``dt_s`` [s].

        Fitted over [1/duration, 1/(2 dt)] (:func:`process_model`), cached per (dt_s, duration_s).

        Raises
        ------
        ConfigError
            If the run does not resolve a band (duration_s <= 2 dt_s) or a value is not positive.
        """
        dt_s, duration_s = float(dt_s), float(duration_s)
        if not (dt_s > 0 and math.isfinite(dt_s)):
            raise ConfigError(f"dt_s: got {dt_s:g} s, expected a finite step > 0 s")
        if not (duration_s > 2.0 * dt_s and math.isfinite(duration_s)):
            raise ConfigError(f"duration_s: got {duration_s:g} s, expected more than two steps "
                              f"(2 dt_s = {2 * dt_s:g} s) to draw technical noise over the band "
                              "[1/duration_s, 1/(2 dt_s)]")
        key = (dt_s, duration_s)
        if key not in self._models:
            fitted = {}  # the pointing axes share one spectrum: fit it once
            for spectrum in self.spectra.values():
                if id(spectrum) not in fitted:
                    fitted[id(spectrum)] = process_model(spectrum, f_low_hz=1.0 / duration_s,
                                                         f_high_hz=0.5 / dt_s)
            self._models[key] = {name: fitted[id(spectrum)] for name, spectrum in self.spectra.items()}
        return dict(self._models[key])

    def discretization_errors(self, *, dt_s: float, duration_s: float,
                              f_max_hz: float | None = None) -> dict[str, float]:
        """How far the drawn sequences' PSDs are from the target spectra, by channel.

        max |S_sampled / S_target - 1| (:meth:`ProcessModel.sampled_psd`) over [1/duration_s,
        f_max_hz] (default a tenth of the Nyquist frequency, 0.05 / dt_s), leaving out band and
        table edges like :func:`process_model`. It adds to the fit error the hold and aliasing of
        piecewise-constant steps: a few 1e-3 for flat and falling spectra, but large for a spectrum
        that rises up to 1/(2 dt_s) (its power there aliases into the step averages as (f dt)^2);
        reduce dt_s or band-limit such a spectrum.

        Parameters
        ----------
        dt_s, duration_s : float
            Step and length of the run [s].
        f_max_hz : float, optional
            Highest frequency compared [Hz], at most 1/(2 dt_s).
        """
        models = self.process_models(dt_s=dt_s, duration_s=duration_s)
        f_max = 0.05 / dt_s if f_max_hz is None else min(float(f_max_hz), 0.5 / dt_s)
        f = np.geomspace(1.0 / duration_s, max(f_max, 1.0 / duration_s), 400)
        return {name: relative_psd_error(models[name].sampled_psd(f, dt_s=dt_s), spectrum.psd(f), f)
                for name, spectrum in self.spectra.items()}

    def generator(self, *, dt_s: float, duration_s: float, seed_sequences) -> NoiseGenerator:
        """A :class:`NoiseGenerator` of all channels, one random stream per particle.

        Parameters
        ----------
        dt_s : float
            Integrator step [s]; each drawn value holds for one step.
        duration_s : float
            Length of the run [s]; with dt_s it sets the band the processes represent.
        seed_sequences : sequence of numpy.random.SeedSequence
            One per particle (an int is taken as ``SeedSequence(int)``).
        """
        models = self.process_models(dt_s=dt_s, duration_s=duration_s) if self.active else {}
        return NoiseGenerator(models, dt_s=dt_s, seed_sequences=seed_sequences)


def technical_noise(setup) -> TechnicalNoise:
    """The :class:`TechnicalNoise` of a validated setup (its ``noise`` section).

    Parameters
    ----------
    setup : saddlectl.config.schema.Setup
        Validated setup.
    """
    noise = setup.noise
    spectra = {}
    phase = spectrum_from_config(noise.rotation_phase)
    if phase is not None:
        spectra["rotation_phase"] = phase
    intensity = spectrum_from_config(noise.relative_intensity)
    if intensity is not None:
        spectra["relative_intensity"] = intensity
    pointing = spectrum_from_config(noise.pointing)
    if pointing is not None:
        for axis in noise.pointing.axes:
            spectra[f"pointing_{axis}"] = pointing
    return TechnicalNoise({name: spectra[name] for name in CHANNELS if name in spectra})
