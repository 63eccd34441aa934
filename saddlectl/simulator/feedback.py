"""Feedback in the simulation loop: the controller protocol, measurement and a cold-damping example."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from saddlectl.checks import finite_array, positive_number
from saddlectl.errors import ConfigError


@runtime_checkable
class Controller(Protocol):
    """What the simulator calls at every sample.

    ``reset()`` before a run; ``step(t, y) -> force`` with ``t`` [s] the sample time and ``y``
    (n_particles, 3) the measured lab-frame positions [m] (NaN rows for escaped particles),
    returning lab-frame forces [N] of the same shape, applied (after the configured delay) and
    held constant until the next sample (zero-order hold).

    Latency: with ``simulate(..., delay_samples=d)`` (any integer d >= 0) the force returned at
    sample k acts during samples k + d, k + d + 1 (until the next one takes over); zero force acts
    during the first d samples. A controller designed for that latency
    (:class:`saddlectl.control.delay.StateSpaceController`, or the bit-true integer
    :class:`saddlectl.control.fixed_point_controller.FixedPointController`, which quantises y to
    ADC words and returns its DAC words times their LSB) carries the d pending forces in its state.
    """

    def reset(self) -> None:
        """Prepare for a new run (called once before the first sample)."""
        ...

    def step(self, t: float, y: np.ndarray) -> np.ndarray:
        """Lab-frame forces [N] (n_particles, 3) from the measured lab positions ``y`` [m] at ``t`` [s]."""
        ...


class ColdDamping:
    """Velocity feedback F = -m gamma_fb v_est, v_est from the difference of successive samples.

    Parameters
    ----------
    mass_kg : float
        Particle mass [kg], finite and > 0.
    gains_per_s : sequence of 3 floats
        Feedback damping rates gamma_fb per lab axis [1/s], finite and >= 0.
    sample_rate_hz : float
        Rate at which :meth:`step` is called [Hz], finite and > 0.

    Raises
    ------
    ConfigError
        A mass or sample rate that is not a finite number > 0, or gains that are not three finite
        rates >= 0.
    """

    def __init__(self, mass_kg: float, gains_per_s, sample_rate_hz: float):
        self.mass_kg = positive_number("mass_kg", mass_kg, unit="kg")
        self.gains = finite_array("gains_per_s", gains_per_s, shape=(3,), unit="1/s")
        if np.any(self.gains < 0):
            raise ConfigError(f"gains_per_s: got {self.gains.tolist()} 1/s, expected damping rates "
                              ">= 0 1/s (a negative rate heats)")
        self.sample_rate_hz = positive_number("sample_rate_hz", sample_rate_hz, unit="Hz")
        self._last: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the previous sample (called before a run)."""
        self._last = None

    def step(self, t: float, y: np.ndarray) -> np.ndarray:
        """Forces ``-m gamma_fb v_est`` [N] from the positions ``y`` [m] (NaN read as 0); zero at the
        first sample."""
        y = np.nan_to_num(np.asarray(y, float))
        if self._last is None:
            self._last = y.copy()
        velocity = (y - self._last) * self.sample_rate_hz
        self._last = y.copy()
        return -self.mass_kg * self.gains * velocity
