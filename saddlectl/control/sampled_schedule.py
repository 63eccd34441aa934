"""The exact covariance of a schedule of LTI LQG designs run as sampled controllers.

:func:`saddlectl.control.lqg.closed_loop_transient` predicts a schedule in continuous time; a
:class:`~saddlectl.control.lqg.ScheduledLqgController` runs it at a sample rate fs: the force
u'_k = -K x_hat_k is held in the lab over [t_k, t_k + h] (h = 1/fs), and the filter is advanced by
the zero-order-hold discretization of the Kalman–Bucy filter, so the force at t_k rests on
measurements up to t_{k-1}. The continuous prediction holds while every closed-loop rate is small
against fs; at |lambda| h ~ 0.8 (a fast recapture filter at 10 MHz) the sampled loop's axial
variance after 6 us differs from it by tens of per cent. This module propagates the sampled loop
itself, exactly, on the exact sampled lab plant (:func:`saddlectl.linear.sampled.discretize_lab_plant`):

    x_{k+1}     = A_d[k] x_k - B_d[k] R(theta_k + Omega h / 2) K x_hat_k + w_k,
    x_hat_{k+1} = (A_f - Gamma_u K - Gamma_y C) x_hat_k + Gamma_y R(theta_k)^T (C_d x_k + v_k),

x the lab-frame deviation from the equilibrium, x_hat the rotating-frame estimate,
Cov(w_k) = W_d[k] and Cov(v_k) = V_d (what the simulator draws).
"""

from __future__ import annotations

import numpy as np

from saddlectl.checks import finite_number, positive_number
from saddlectl.control.lqg import RotatingLqgController, schedule_start
from saddlectl.errors import ConfigError
from saddlectl.frames import frame_transform, inverse_frame_transform, rotation
from saddlectl.linalg.symmetric import symmetrize
from saddlectl.linear.sampled import discretize_lab_plant

#: Tolerance [samples] on a requested time being a sample instant t_k = k / fs.
SAMPLE_TIME_RTOL = 1e-6

__all__ = ["sampled_closed_loop_transient"]


def sampled_closed_loop_transient(stages, covariance0, times_s, *, model, sample_rate_hz: float,
                                  theta0_rad: float = 0.0) -> np.ndarray:
    """Covariance of [x'; x_hat'] at sample instants under a schedule run as sampled controllers.

    The exact counterpart of :func:`~saddlectl.control.lqg.closed_loop_transient` for what the
    simulator runs: :class:`~saddlectl.control.lqg.ScheduledLqgController` (``on_s = 0``) of
    :class:`~saddlectl.control.lqg.RotatingLqgController` stages at ``sample_rate_hz`` on the
    linear plant (module docstring). Stage i runs from the first sample at or after ``start_i``
    (half a sample of slack, as the controller); the estimate carries over.

    Parameters
    ----------
    stages : sequence of (float, LqgDesign)
        (start [s], design), the first start 0, increasing; one Omega for all.
    covariance0 : ndarray (6, 6) or (12, 12)
        Rotating-frame covariance at t = 0 [m^2, m^2/s, m^2/s^2] of x' alone (zero estimate) or of
        [x'; x_hat'].
    times_s : array_like
        Sorted sample instants k / fs >= 0 [s].
    model : TrapModel
        The setup the designs were made for (with a ``detection`` section).
    sample_rate_hz : float
        fs [Hz].
    theta0_rad : float
        Saddle angle at t = 0 [rad].

    Returns
    -------
    ndarray (n_times, 12, 12)
        Rotating-frame covariances of [x'; x_hat'] [m^2, m^2/s, m^2/s^2].

    Raises
    ------
    ConfigError
        Bad stages or covariance, designs of different plants
        (:func:`~saddlectl.control.lqg.schedule_start`), times that are not sorted sample instants.
    """
    stages, cov = schedule_start(stages, covariance0)
    fs = positive_number("sample_rate_hz", sample_rate_hz, unit="Hz")
    theta0 = finite_number("theta0_rad", theta0_rad, unit="rad")
    omega = float(stages[0][1].omega_rad_s)
    times = np.asarray(times_s, float)
    ks = np.rint(times * fs)
    if times.ndim != 1 or times.size == 0 or np.any(ks < 0) or np.any(np.diff(ks) < 0) \
            or np.any(np.abs(times * fs - ks) > SAMPLE_TIME_RTOL * np.maximum(ks, 1.0)):
        raise ConfigError(f"times_s: expected sorted sample instants k / fs >= 0 (fs = {fs:.6g} Hz)")
    ks = ks.astype(np.int64)
    n = int(ks[-1])
    eq = np.asarray(model.equilibrium_state, float)[:3]
    filters = [RotatingLqgController(d, fs, eq, 1, theta0_rad=theta0).filter_matrices for _, d in stages]
    starts = np.array([float(s) for s, _ in stages])
    h = 1.0 / fs
    active = np.searchsorted(starts, np.arange(n) * h + 0.5 * h, side="right") - 1
    plant = discretize_lab_plant(model, omega, fs, n_samples=max(n, 1), theta0_rad=theta0)
    # the initial covariance of [x_lab; x_hat'], x_lab = T(theta0) x'
    t0 = np.eye(12)
    t0[:6, :6] = frame_transform(theta0, omega)
    sigma = t0 @ cov @ t0.T
    out = np.empty((ks.size, 12, 12))
    c_rot = np.hstack([np.eye(3), np.zeros((3, 3))])
    for k in range(n + 1):
        for j in np.flatnonzero(ks == k):
            back = np.eye(12)
            back[:6, :6] = inverse_frame_transform(theta0 + omega * k * h, omega)
            out[j] = symmetrize(back @ sigma @ back.T)
        if k == n:
            break
        design = stages[active[k]][1]
        a_f, g_y, g_u = filters[active[k]]
        theta = theta0 + omega * k * h
        r_k = rotation(theta)
        f = np.zeros((12, 12))
        f[:6, :6] = plant.A_d[k]
        f[:6, 6:] = -plant.B_d[k] @ rotation(theta + 0.5 * omega * h) @ design.K
        f[6:, :6] = g_y @ r_k.T @ plant.C_d
        f[6:, 6:] = a_f - g_u @ design.K - g_y @ c_rot
        q = np.zeros((12, 12))
        q[:6, :6] = plant.W_d[k]
        q[6:, 6:] = g_y @ r_k.T @ plant.V_d @ r_k @ g_y.T
        sigma = f @ sigma @ f.T + q
    return out
