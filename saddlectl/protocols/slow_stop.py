"""The slow stop of the rotation held by feedback: a linear ramp omega0 -> 0 snapped to the orientation.

A linear ramp of Omega from omega0 to 0 over tau turns the saddle by omega0 tau / 2; tau is
snapped to the nearest duration that ends with the inverted axis along the target direction
(:func:`~saddlectl.protocols.optimal.orientation_targets`). The feedback (an MPC of the forces,
:mod:`saddlectl.control.mpc`) holds the particle through the unstable band and for ``hold_s``
after Omega reaches 0, then releases it for the free expansion.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from saddlectl.linear.gaussian import LinearGaussianModel
from saddlectl.protocols.optimal import orientation_targets
from saddlectl.protocols.protocol import Protocol

__all__ = ["SlowStop", "slow_stop"]


@dataclass(frozen=True)
class SlowStop:
    """The protocols of a slow stop (see :func:`slow_stop`).

    Attributes
    ----------
    with_feedback : Protocol
        The ramp with a feedback window from 0 to ``ramp_duration_s + hold_s`` and the force limit.
    without_feedback : Protocol
        The same Omega(t) without feedback.
    ramp_duration_s : float
        tau [s], the ramp's duration after snapping to the orientation.
    duration_s : float
        tau + hold + expansion [s], the whole protocol.
    """

    with_feedback: Protocol
    without_feedback: Protocol
    ramp_duration_s: float
    duration_s: float


def slow_stop(lgm: LinearGaussianModel, *, omega0_rad_s: float, ramp_duration_s: float, expansion_s: float,
              direction_rad: float, theta0_rad: float, omega_max_rad_s: float, slew_limit_rad_s2: float,
              force_limit_N: float, hold_s: float = 1e-6) -> SlowStop:
    """The slow linear stop omega0 -> 0, held by feedback, then released.

    Parameters
    ----------
    lgm : LinearGaussianModel
        The plant (its orientation of the inverted axis).
    omega0_rad_s : float
        Omega at t = 0 [rad/s].
    ramp_duration_s : float
        Wanted duration [s] of the ramp; the nearest one that ends on the orientation is taken.
    expansion_s : float
        Free expansion [s] after the release.
    direction_rad : float
        Lab direction [rad] the inverted axis should point along when Omega reaches 0.
    theta0_rad : float
        Saddle angle at t = 0 [rad].
    omega_max_rad_s : float
        Upper bound of Omega [rad/s].
    slew_limit_rad_s2 : float
        |dOmega/dt| bound [rad/s^2]; raised to omega0 / tau if the ramp needs more.
    force_limit_N : float
        Bound [N] of each feedback force component.
    hold_s : float
        Feedback kept on after Omega reaches 0 [s].

    Returns
    -------
    SlowStop
    """
    targets = orientation_targets(lgm, direction_rad, theta0_rad,
                                  theta0_rad + omega0_rad_s * ramp_duration_s)
    durations = 2.0 * (targets - theta0_rad) / omega0_rad_s
    durations = durations[durations > 0]
    tau = float(durations[np.argmin(np.abs(durations - ramp_duration_s))])
    total = tau + hold_s + expansion_s
    kwargs = {"omega_max_rad_s": omega_max_rad_s,
              "slew_limit_rad_s2": max(slew_limit_rad_s2, omega0_rad_s / tau),
              "theta0_rad": theta0_rad}
    knots_t = np.array([0.0, tau, total])
    knots_w = np.array([omega0_rad_s, 0.0, 0.0])
    with_fb = Protocol(knots_t, knots_w, feedback_windows_s=((0.0, tau + hold_s),),
                       force_limit_N=force_limit_N, label="slow ramp held by MPC, feedback off after",
                       **kwargs).check()
    without = Protocol(knots_t, knots_w, label="slow ramp, no feedback", **kwargs).check()
    return SlowStop(with_fb, without, tau, total)
