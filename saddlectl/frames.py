"""Rotations about the beam axis and the lab <-> rotating frame transforms (the only place they are built).

Conventions
-----------
The saddle turns about the lab z axis by the angle ``theta(t)``, ``d theta/dt = Omega(t)``.
Rotating-frame components (primed) map to lab components by ``r = R(theta) r'`` with

    R(theta) = [[cos, -sin, 0], [sin, cos, 0], [0, 0, 1]] = exp(theta J),
    J = [[0, -1, 0], [1, 0, 0], [0, 0, 0]].

The rotating-frame state ``x' = [r', v']`` uses the velocity seen in the rotating frame, so the lab
state is ``x = T(theta) x'`` with ``T = [[R, 0], [Omega R J, R]]`` (``v = R v' + Omega J r``; ``J r``
is ``z_hat x r``). A rotating-frame velocity includes ``-Omega z_hat x r'`` and is never a temperature.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

#: The frames a quantity is given in: the lab frame and the frame turning with the saddle.
FRAMES = ("lab", "rotating")

#: Generator of rotations about z: ``R(phi) = exp(phi J)``, ``J v = z_hat x v``.
ROTATION_GENERATOR = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


def rotation(theta_rad) -> np.ndarray:
    """R(theta) (..., 3, 3): rotating-frame components to lab components, for any shape of ``theta_rad``."""
    theta = np.asarray(theta_rad, float)
    c, s = np.cos(theta), np.sin(theta)
    out = np.zeros((*theta.shape, 3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = c, -s, s, c
    out[..., 2, 2] = 1.0
    return out


def rotation_casadi(theta_rad) -> ca.SX:
    """R(theta_rad) as a CasADi expression (SX or MX ``theta_rad`` [rad])."""
    c, s = ca.cos(theta_rad), ca.sin(theta_rad)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def block_rotation(theta_rad) -> np.ndarray:
    """diag(R(theta), R(theta)) (..., 6, 6): rotates positions and velocities alike."""
    r = rotation(theta_rad)
    out = np.zeros((*r.shape[:-2], 6, 6))
    out[..., :3, :3] = r
    out[..., 3:, 3:] = r
    return out


def frame_transform(theta_rad, omega_rad_s) -> np.ndarray:
    """T(theta) (..., 6, 6) with ``x_lab = T x_rot``: ``[[R, 0], [Omega R J, R]]``.

    Parameters
    ----------
    theta_rad : float or ndarray
        Frame angle [rad]; any shape (the result has that shape plus (6, 6)).
    omega_rad_s : float or ndarray
        Rotation rate d theta/dt [rad/s], broadcast against ``theta_rad``.
    """
    r = rotation(theta_rad)
    w = np.asarray(omega_rad_s, float)[..., None, None]
    out = np.zeros((*np.broadcast_shapes(r.shape[:-2], w.shape[:-2]), 6, 6))
    out[..., :3, :3] = r
    out[..., 3:, 3:] = r
    out[..., 3:, :3] = w * (r @ ROTATION_GENERATOR)
    return out


def inverse_frame_transform(theta_rad, omega_rad_s) -> np.ndarray:
    """T(theta)^-1 (..., 6, 6) with ``x_rot = T^-1 x_lab``: ``[[R^T, 0], [-Omega J R^T, R^T]]``."""
    rt = np.swapaxes(rotation(theta_rad), -1, -2)
    w = np.asarray(omega_rad_s, float)[..., None, None]
    out = np.zeros((*np.broadcast_shapes(rt.shape[:-2], w.shape[:-2]), 6, 6))
    out[..., :3, :3] = rt
    out[..., 3:, 3:] = rt
    out[..., 3:, :3] = -w * (ROTATION_GENERATOR @ rt)
    return out


def frame_transform_rate(theta_rad, omega_rad_s) -> np.ndarray:
    """dT/dt (..., 6, 6) at constant Omega: ``[[Omega R J, 0], [Omega^2 R J^2, Omega R J]]``."""
    r = rotation(theta_rad)
    w = np.asarray(omega_rad_s, float)[..., None, None]
    rj = r @ ROTATION_GENERATOR
    out = np.zeros((*np.broadcast_shapes(r.shape[:-2], w.shape[:-2]), 6, 6))
    out[..., :3, :3] = w * rj
    out[..., 3:, 3:] = w * rj
    out[..., 3:, :3] = w**2 * (rj @ ROTATION_GENERATOR)
    return out


def lab_to_rotating(position_m: np.ndarray, velocity_m_s: np.ndarray, theta_rad, omega_rad_s):
    """Rotating-frame position and velocity from lab ones (arrays ``(..., 3)``).

    ``r' = R^T r`` and ``v' = R^T v - Omega z_hat x r'``; ``theta_rad`` and ``omega_rad_s``
    broadcast against the leading dimensions. Returns ``(r', v')`` [m, m/s].
    """
    rt = np.swapaxes(rotation(theta_rad), -1, -2)
    r_rot = np.einsum("...ij,...j->...i", rt, np.asarray(position_m, float))
    v_rot = np.einsum("...ij,...j->...i", rt, np.asarray(velocity_m_s, float))
    w = np.asarray(omega_rad_s, float)[..., None]
    v_rot = v_rot - w * (r_rot @ ROTATION_GENERATOR.T)
    return r_rot, v_rot
