"""A protocol held by feedback for a window, then open (and released): its coherence figures.

The feedback window's prediction is a sampled closed loop (e.g.
:func:`saddlectl.control.mpc.predict_closed_loop`): its covariances at the sample times are taken
as they are (a compact state, whose determinants need no special care). From the window's end the
open saddle A(theta(t)) runs on from the closed loop's last state and, with the protocol's
``light_off_s``, free flight after it.
"""

from __future__ import annotations

import math

import numpy as np

from saddlectl.linear.gaussian import free_jacobian
from saddlectl.protocols.coherence import CoherencePropagation, propagate_coherence
from saddlectl.protocols.coherence_function import (
    CoherenceFunction,
    exact_coherence,
    gas_decoherence_of,
    no_decoherence,
)


def _window_end(feedback_end_s: float, sample_rate_hz: float) -> tuple[int, float]:
    """(sample index, time [s]) of the closed loop's last state: the sample at (or next to) the end."""
    k_end = round(feedback_end_s * sample_rate_hz)
    return k_end, k_end / sample_rate_hz


def _open_tail(lgm, protocol, t_end: float):
    """(A(s), light-off time after t_end [s] or inf) of the open part, s counted from t_end."""
    off = math.inf if protocol.light_off_s is None else protocol.light_off_s - t_end
    free = free_jacobian(lgm.model.damping_rate_per_s)
    return (lambda s: lgm.A(protocol.theta(t_end + s)) if s < off else free), off


def feedback_then_open_coherence(lgm, protocol, closed_covariances: np.ndarray, *,
                                 feedback_end_s: float, sample_rate_hz: float, times_s,
                                 noise_on=None, noise_off=None) -> CoherencePropagation:
    """Closed loop up to the end of its window, then the open saddle (Gaussian propagation).

    Parameters
    ----------
    lgm : LinearGaussianModel
        The lab-frame model.
    protocol : Protocol
        theta(t) and ``light_off_s`` (after the window, or None).
    closed_covariances : ndarray (n, 6, 6)
        Closed-loop lab covariances at the samples k / ``sample_rate_hz``.
    feedback_end_s : float
        End of the feedback window [s].
    sample_rate_hz : float
        The closed loop's sample rate [Hz].
    times_s : sequence of floats
        Output times [s].
    noise_on, noise_off : ndarray (6, 6), optional
        Q [m^2/s^3] of the open part with the light on (default ``lgm.noise``) and off
        (``lgm.gas_noise``).

    Returns
    -------
    CoherencePropagation
    """
    k_end, t_end = _window_end(feedback_end_s, sample_rate_hz)
    times = np.asarray(times_s, float)
    before = times[times <= t_end]
    head = CoherencePropagation.from_covariances(
        before, closed_covariances[np.rint(before * sample_rate_hz).astype(int)], mass_kg=lgm.mass_kg)
    after_t = np.r_[0.0, times[times > t_end] - t_end]
    q_on = lgm.noise if noise_on is None else noise_on
    q_off = lgm.gas_noise if noise_off is None else noise_off
    jacobian, off = _open_tail(lgm, protocol, t_end)
    tail = propagate_coherence(jacobian, after_t, closed_covariances[k_end], mass_kg=lgm.mass_kg,
                               noise=lambda s: q_on if s < off else q_off,
                               fastest_rate_rad_s=lgm.series.rate_scale_rad_s,
                               breaks_s=[off] if math.isfinite(off) else ())
    return CoherencePropagation(
        times, np.concatenate([head.covariances, tail.covariances[1:]]),
        np.concatenate([head.marginal_determinants, tail.marginal_determinants[1:]]),
        np.concatenate([head.log_determinant, tail.log_determinant[1:]]), lgm.mass_kg)


def feedback_then_open_exact(lgm, protocol, closed_covariances: np.ndarray, *, feedback_end_s: float,
                             sample_rate_hz: float, duration_s: float, axis: int, gas: bool = True,
                             recoil: bool = True) -> CoherenceFunction:
    """:class:`CoherenceFunction` at T [s]: Gaussian (feedback, quadratic gas) up to the end of the
    window, the gas as collisions on the open tail (arguments as
    :func:`feedback_then_open_coherence`; ``gas``, ``recoil``: which decoherence acts)."""
    k_end, t_end = _window_end(feedback_end_s, sample_rate_hz)
    jacobian, off = _open_tail(lgm, protocol, t_end)
    recoil_q, zero = (lgm.noise - lgm.gas_noise) * recoil, np.zeros((6, 6))
    return exact_coherence(jacobian, closed_covariances[k_end], duration_s=duration_s - t_end,
                           mass_kg=lgm.mass_kg, gaussian_noise=lambda s: recoil_q if s < off else zero,
                           decoherence=gas_decoherence_of(lgm.model) if gas else no_decoherence,
                           axis=axis, fastest_rate_rad_s=lgm.series.rate_scale_rad_s,
                           breaks_s=[off] if math.isfinite(off) else ())
