"""Rotation schedules Omega(t) and their exact integral theta(t)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy import integrate

from saddlectl.errors import ConfigError

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(8)


class OmegaSchedule:
    """Omega(t) [rad/s] with theta(t) = theta0 + integral_0^t Omega, evaluated exactly.

    Build with :meth:`constant`, :meth:`piecewise_linear` or :meth:`from_callable`, or let
    :meth:`coerce` turn a number, a ``(times, values)`` pair or a callable into a schedule.
    For piecewise-linear schedules theta is the exact quadratic integral; for callables it is
    adaptive quadrature (relative tolerance 1e-13) from 0 to the first requested time, then an
    8-point Gauss–Legendre rule per interval of the requested (sorted) times.
    """

    def __init__(self, omega: Callable[[np.ndarray], np.ndarray],
                 theta: Callable[[np.ndarray], np.ndarray], description: str):
        self._omega = omega
        self._theta = theta
        self.description = description

    def omega(self, t) -> np.ndarray:
        """Omega(t) [rad/s]."""
        return np.asarray(self._omega(np.asarray(t, float)), float)

    def theta(self, t) -> np.ndarray:
        """theta(t) [rad], the integral of Omega from 0 (plus theta0)."""
        return np.asarray(self._theta(np.asarray(t, float)), float)

    @classmethod
    def constant(cls, omega_rad_s: float, theta0_rad: float = 0.0) -> OmegaSchedule:
        """Constant rotation rate."""
        w = float(omega_rad_s)
        return cls(lambda t: np.full_like(t, w), lambda t: theta0_rad + w * t,
                   f"constant {w:.6g} rad/s")

    @classmethod
    def piecewise_linear(cls, times_s: Sequence[float], omegas_rad_s: Sequence[float],
                         theta0_rad: float = 0.0) -> OmegaSchedule:
        """Linear interpolation between (time, Omega) knots, constant beyond the ends."""
        ts = np.asarray(times_s, float)
        ws = np.asarray(omegas_rad_s, float)
        if ts.ndim != 1 or ts.shape != ws.shape or ts.size < 1:
            raise ConfigError(f"omega schedule: times and values need equal 1-D lengths, got "
                              f"{ts.shape} and {ws.shape}")
        if np.any(np.diff(ts) <= 0):
            raise ConfigError("omega schedule: times must be strictly increasing")
        # cumulative integral at the knots (trapezoids are exact for linear pieces)
        at_knots = theta0_rad + ws[0] * ts[0] + np.concatenate(
            [[0.0], np.cumsum(np.diff(ts) * (ws[1:] + ws[:-1]) / 2)])
        slopes = np.append(np.diff(ws) / np.diff(ts), 0.0)  # constant after the last knot

        def omega(t):
            return np.interp(t, ts, ws)

        def theta(t):
            t = np.asarray(t, float)
            i = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, ts.size - 1)
            dt = t - ts[i]
            after = at_knots[i] + ws[i] * dt + 0.5 * slopes[i] * dt**2
            return np.where(t < ts[0], theta0_rad + ws[0] * t, after)

        return cls(omega, theta, f"piecewise linear over {ts.size} knots")

    @classmethod
    def from_callable(cls, func: Callable[[np.ndarray], np.ndarray],
                      theta0_rad: float = 0.0) -> OmegaSchedule:
        """Any vectorised callable Omega(t) [rad/s]."""

        def scalar(s):
            return float(np.asarray(func(np.array([s])), float).ravel()[0])

        def theta(t):
            t = np.asarray(t, float)
            flat = t.ravel()
            order = np.argsort(flat)
            start = flat[order[0]] if flat.size else 0.0
            # from 0 to the first requested time (possibly long): adaptive quadrature
            head = integrate.quad(scalar, 0.0, start, limit=10000, epsabs=0.0, epsrel=1e-13)[0]
            grid = flat[order]
            a, b = grid[:-1], grid[1:]
            mid, half = (a + b) / 2, (b - a) / 2
            nodes = mid[:, None] + half[:, None] * _GL_NODES[None, :]
            pieces = (np.asarray(func(nodes), float) * _GL_WEIGHTS).sum(axis=1) * half
            out = np.empty_like(flat)
            out[order] = theta0_rad + head + np.concatenate([[0.0], np.cumsum(pieces)])
            return out.reshape(t.shape)

        return cls(lambda t: np.asarray(func(t), float) * np.ones_like(t), theta,
                   "callable")

    @classmethod
    def coerce(cls, omega) -> OmegaSchedule:
        """Turn a number, a ``(times, values)`` pair, a callable or a schedule into a schedule."""
        if isinstance(omega, OmegaSchedule):
            return omega
        if isinstance(omega, int | float | np.floating | np.integer):
            return cls.constant(float(omega))
        if callable(omega):
            return cls.from_callable(omega)
        if isinstance(omega, Sequence | np.ndarray) and len(omega) == 2:
            return cls.piecewise_linear(omega[0], omega[1])
        raise ConfigError(f"omega: got {omega!r}, expected a rate in rad/s, a (times, values) "
                          "pair or a callable")
