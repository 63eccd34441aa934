"""A force tone injected by the controller, and the lock-in that demodulates the measured position.

:class:`ToneInjection` is a controller for :func:`saddlectl.simulator.simulate`: it adds a lab
force tone ``F0 cos(2 pi f0 t)`` to an inner controller's force (or to none) and demodulates the
measured position of one axis with a Hann window (:func:`hann_window`) over consecutive segments,

    Z = (2 / sum_k w_k) sum_k w_k (y_k - y_eq) e^{-i 2 pi f0 t_k},

per particle and segment (:mod:`saddlectl.verification.lockin` gives its expected noise).
"""

from __future__ import annotations

import numpy as np

__all__ = ["ToneInjection", "hann_window"]


def hann_window(n_samples: int) -> np.ndarray:
    """Periodic-centred Hann window ``sin^2(pi (k + 1/2) / N)`` of ``n_samples`` points (dimensionless)."""
    k = np.arange(int(n_samples))
    return np.sin(np.pi * (k + 0.5) / n_samples) ** 2


class ToneInjection:
    """Controller: a lab force tone (plus an inner controller's force) and a lock-in on y.

    Parameters
    ----------
    force_N : sequence of 3 floats
        Tone amplitude F0 along lab x, y, z [N]: the force is ``F0 cos(2 pi f0 t)``.
    frequency_hz : float
        f0 [Hz].
    sample_dt_s : float
        Sample period h [s] of the simulator's controller calls.
    n_particles : int
    axis : int
        Lab axis (0, 1, 2) the lock-in demodulates.
    reference_m : float
        Subtracted from the measured position before demodulation [m].
    start_s : float
        Time of the first segment [s].
    n_segment_samples, n_segments : int
        Segment length (samples) and number of segments.
    inner : Controller, optional
        Whose force is added (feedback).

    Attributes
    ----------
    lockin_m : ndarray (n_segments, n_particles), complex
        Z per segment and particle [m] after the run.
    """

    def __init__(self, force_N, frequency_hz: float, sample_dt_s: float, n_particles: int, *,
                 axis: int, reference_m: float, start_s: float, n_segment_samples: int,
                 n_segments: int, inner=None):
        h = float(sample_dt_s)
        omega = 2 * np.pi * float(frequency_hz)
        # the force is held over [t_k, t_k + h]: its fundamental is sinc(omega h / 2) times the
        # mid-sample value, so F0 / sinc gives the amplitude F0 at f0
        self.force = np.asarray(force_N, float) / np.sinc(omega * h / (2 * np.pi))
        self.omega, self.h, self.inner = omega, h, inner
        self.axis, self.reference = int(axis), float(reference_m)
        self.first = int(np.ceil(start_s / h - 1e-9))
        self.length, self.n_segments = int(n_segment_samples), int(n_segments)
        self.window = hann_window(self.length) * (2.0 / np.sum(hann_window(self.length)))
        self.n_particles = int(n_particles)
        self.reset()

    def reset(self) -> None:
        """Restart at the first sample with empty lock-in sums (and reset the inner controller)."""
        self.count = 0
        self.lockin_m = np.zeros((self.n_segments, self.n_particles), complex)
        if self.inner is not None:
            self.inner.reset()

    def step(self, t: float, y: np.ndarray) -> np.ndarray:
        """Force [N] (n_particles, 3) for the measured lab positions ``y`` [m] at time ``t`` [s]:
        the inner controller's plus the tone; the samples of the segments are demodulated."""
        k = self.count - self.first
        self.count += 1
        if 0 <= k < self.length * self.n_segments:
            seg, j = divmod(k, self.length)
            value = np.nan_to_num(np.asarray(y, float)[:, self.axis] - self.reference)
            self.lockin_m[seg] += self.window[j] * np.exp(-1j * self.omega * t) * value
        force = np.zeros((self.n_particles, 3)) if self.inner is None else \
            np.array(self.inner.step(t, y), float)
        return force + self.force * np.cos(self.omega * (t + 0.5 * self.h))
