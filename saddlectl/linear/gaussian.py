"""The lab-frame linear-Gaussian model of the trap: J(theta), the force noise and the propagation of moments.

About the on-axis equilibrium s_eq = (0, 0, z_eq, 0, 0, 0) (an equilibrium for every saddle angle),
the lab-frame deviation obeys ds = J(theta(t)) s dt + dW with the Jacobian J(theta) of the CasADi
lab dynamics (:class:`saddlectl.linear.lab.JacobianSeries`, exact in cos/sin 2 theta) and
white velocity noise of intensity Q = diag(0, 0, 0, S_F / m^2) (two-sided force PSD S_F per lab
axis, :attr:`saddlectl.model.TrapModel.force_psd_two_sided`: gas and photon recoil). Mean and
covariance obey

    dm/dt = J m,    dP/dt = J P + P J' + Q     (differential Lyapunov equation),

integrated here with an adaptive Dormand–Prince 8(5,3) scheme on the exact theta(t) of a drive
(:class:`saddlectl.drive.Drive`). A drive with a light-off time (``power_off_s`` = t_off, the light
switched off) is integrated in two pieces, restarted at t_off from the state there: from then on
the particle flies freely, J = the free-particle Jacobian (:func:`free_jacobian`, gas damping only)
and Q the gas noise alone (no photon recoil).

The initial states of a protocol and its objectives are in :mod:`saddlectl.protocols.gaussian`.
"""

from __future__ import annotations

import itertools
import math
from typing import NamedTuple

import casadi as ca
import numpy as np
from scipy import integrate

from saddlectl.drive import Drive
from saddlectl.errors import ConfigError, SolverError
from saddlectl.linalg.gaussian_samples import gaussian_samples
from saddlectl.linear.lab import linearization

__all__ = ["LinearGaussianModel", "Propagation", "as_drive", "fastest_rate_rad_s", "free_jacobian",
           "oscillator_jacobian", "velocity_noise", "white_force_psd"]


class Propagation(NamedTuple):
    """Lab-frame means and covariances of the linear-Gaussian state at the requested times."""

    #: means (n_times, 6) [m, m/s]
    means: np.ndarray
    #: symmetrised covariances (n_times, 6, 6) [m^2, m^2/s, m^2/s^2]
    covariances: np.ndarray


class LinearGaussianModel:
    """The lab-frame linear-Gaussian model of one :class:`~saddlectl.model.TrapModel`.

    Parameters
    ----------
    model : TrapModel
    recoil : bool, optional
        Include photon-recoil force noise (default: the setup's ``forces.photon_recoil``).

    Attributes
    ----------
    noise : ndarray (6, 6)
        Q [m^2/s^3] with the light on (gas, and recoil per ``recoil``).
    gas_noise : ndarray (6, 6)
        Q [m^2/s^3] of the gas alone (the light off).
    """

    def __init__(self, model, recoil: bool | None = None):
        if model.setup.beam.ellipticity:
            raise ConfigError("beam.ellipticity: protocols assume the ideal (round) saddle; got "
                              f"{model.setup.beam.ellipticity!r}, expected 0")
        self.model = model
        self.series = linearization(model).series(0.0)
        self.mass_kg = model.mass_kg
        self.equilibrium = np.asarray(model.equilibrium_state, float)
        self.force_psd = white_force_psd(model, recoil=recoil)
        self.noise = velocity_noise(self.force_psd, self.mass_kg)
        self.gas_noise = velocity_noise(model.gas_force_psd_two_sided, self.mass_kg)
        self.input_matrix = np.vstack([np.zeros((3, 3)), np.eye(3) / self.mass_kg])

    # ------------------------------------------------------------------ dynamics
    def A(self, theta_rad) -> np.ndarray:
        """J(theta_rad), shape ``(*theta_rad.shape, 6, 6)`` [1/s, 1/s^2]."""
        return self.series(theta_rad)

    def casadi_A(self, theta_rad):
        """J(theta_rad) as a CasADi expression of a symbolic angle (same Fourier series)."""
        out = ca.DM(self.series.base)
        for m, c, s in zip(self.series.harmonics, self.series.cos, self.series.sin, strict=True):
            out = out + ca.DM(c) * ca.cos(m * theta_rad) + ca.DM(s) * ca.sin(m * theta_rad)
        return out

    def inverted_axis_angle(self, theta_rad: float) -> float:
        """Lab angle [rad, in [0, pi)] of the expanding (negative-stiffness) transverse axis at rest.

        From the eigenvectors of the transverse stiffness block of J(theta) (Omega = 0).
        """
        block = self.A(np.asarray(theta_rad, float))[3:5, :2]
        values, vectors = np.linalg.eigh(0.5 * (block + block.T))
        if values[-1] <= 0:
            raise SolverError("the saddle has no inverted transverse axis at rest")
        v = vectors[:, -1]
        return float(math.atan2(v[1], v[0]) % math.pi)

    def inverted_rate_per_s(self) -> float:
        """Growth rate kappa [1/s] of the position along the inverted axis at Omega = 0 (undamped)."""
        block = self.A(np.asarray(0.0))[3:5, :2]
        return float(math.sqrt(np.max(np.linalg.eigvalsh(0.5 * (block + block.T)))))

    def sample_initial_states(self, covariance: np.ndarray, n: int, seed) -> np.ndarray:
        """(n, 6) lab states about the equilibrium drawn from N(0, covariance)."""
        return gaussian_samples(covariance, n, seed=np.random.default_rng(seed), mean=self.equilibrium)

    # ------------------------------------------------------------------ propagation
    def propagate(self, drive, times_s, covariance0: np.ndarray, mean0=None, *,
                  rtol: float = 1e-10) -> Propagation:
        """Mean and covariance of the lab-frame deviation at ``times_s`` (sorted, within [0, T']).

        Parameters
        ----------
        drive : Drive or Protocol
            Omega(t) [rad/s] and its exact theta(t) [rad] (:class:`~saddlectl.drive.Drive`; a
            :class:`~saddlectl.protocols.protocol.Protocol` gives its ``drive``), with its light-off
            time ``power_off_s``. Beyond a piecewise-linear drive's last knot Omega stays at its last
            value (0 for a stopping ramp).
        times_s : array_like
            Sorted times >= 0 [s].
        covariance0 : ndarray (6, 6)
            Lab-frame covariance at t = 0 [m^2, m^2/s, m^2/s^2].
        mean0 : ndarray (6,), optional
            Mean deviation at t = 0 [m, m/s] (default 0).
        rtol : float
            Relative tolerance of the integration (absolute: ``rtol * 1e-3`` in scaled units).

        When the drive has a light-off time t_off, the integration stops at t_off and restarts
        there from the state reached, with the free-particle Jacobian (:func:`free_jacobian` of the
        gas damping) and the gas noise :attr:`gas_noise` (no recoil); the same tolerances on both
        pieces.

        Returns
        -------
        means : ndarray (n, 6)
            [m, m/s].
        covariances : ndarray (n, 6, 6)
            [m^2, m^2/s, m^2/s^2].
        """
        drive = as_drive(drive)
        times = np.asarray(times_s, float)
        if times.ndim != 1 or np.any(np.diff(times) < 0) or times[0] < 0:
            raise ConfigError("propagate: times must be sorted and non-negative")
        m0 = np.zeros(6) if mean0 is None else np.asarray(mean0, float)
        scale = np.sqrt(np.maximum(np.diag(covariance0), 1e-300))
        inv = 1.0 / scale

        def rhs_of(a_scaled, q_scaled):
            def rhs(t, y):
                a = a_scaled(t)
                p = y[6:].reshape(6, 6)
                ap = a @ p
                return np.concatenate([a @ y[:6], (ap + ap.T + q_scaled).ravel()])
            return rhs

        lit = rhs_of(lambda t: inv[:, None] * self.A(drive.theta(t)) * scale[None, :],
                     inv[:, None] * self.noise * inv[None, :])
        free_scaled = inv[:, None] * free_jacobian(self.model.damping_rate_per_s) * scale[None, :]
        dark = rhs_of(lambda t: free_scaled, inv[:, None] * self.gas_noise * inv[None, :])
        off = drive.power_off_s
        off = math.inf if off is None else max(float(off), 0.0)

        y0 = np.concatenate([m0 * inv, (inv[:, None] * covariance0 * inv[None, :]).ravel()])
        sol_y = np.repeat(y0[:, None], times.size, axis=1)
        # the Jacobian turns at 2 Omega: bound the step by a fraction of the fastest rate
        fastest = 2 * fastest_rate_rad_s(drive) + self.series.rate_scale_rad_s
        # one integration per piece (light on, then off), restarted from the state at the break
        edges = [0.0, *([off] if 0.0 < off < times[-1] else []), float(times[-1])]
        y = y0
        for a, b in itertools.pairwise(edges):
            if b <= a:
                continue
            inside = (times > a) & (times < b)
            sol = integrate.solve_ivp(lit if a < off else dark, (a, b), y, method="DOP853",
                                      t_eval=np.r_[times[inside], b], rtol=rtol,
                                      atol=rtol * 1e-3, max_step=1.0 / fastest)
            if not sol.success:
                raise SolverError(f"covariance propagation failed: {sol.message}")
            sol_y[:, inside] = sol.y[:, :-1]
            sol_y[:, times == b] = sol.y[:, -1:]
            y = sol.y[:, -1]
        means = sol_y[:6].T * scale
        covs = sol_y[6:].T.reshape(-1, 6, 6) * scale[None, :, None] * scale[None, None, :]
        return Propagation(means, 0.5 * (covs + covs.transpose(0, 2, 1)))


def white_force_psd(model, *, recoil: bool | None = None) -> np.ndarray:
    """Two-sided white force PSD [N^2 s] per lab axis, (3,), with photon recoil on, off or as set up.

    Parameters
    ----------
    model : TrapModel
    recoil : bool, optional
        Add the photon recoil (:attr:`~saddlectl.model.TrapModel.recoil_force_psd_two_sided`) to
        the gas noise; None (default) follows the setup's ``forces.photon_recoil``
        (:attr:`~saddlectl.model.TrapModel.force_psd_two_sided`).
    """
    if recoil is None:
        return model.force_psd_two_sided
    if recoil:
        return model.gas_force_psd_two_sided + model.recoil_force_psd_two_sided
    return model.gas_force_psd_two_sided


def as_drive(drive) -> Drive:
    """The :class:`~saddlectl.drive.Drive` of ``drive``: a drive itself, or the ``drive`` of a protocol.

    Raises
    ------
    ConfigError
        ``drive`` is neither a :class:`~saddlectl.drive.Drive` nor has one as its ``drive``.
    """
    if isinstance(drive, Drive):
        return drive
    inner = getattr(drive, "drive", None)
    if isinstance(inner, Drive):
        return inner
    raise ConfigError(f"drive: got a {type(drive).__name__}, expected a saddlectl.drive.Drive "
                      "(or a Protocol, whose drive is used)")


def fastest_rate_rad_s(drive: Drive) -> float:
    """The largest |Omega| [rad/s] of a drive: its knots, its constant rate, or the modulation's peak.

    Raises
    ------
    ConfigError
        A callable drive (its peak rate is not known).
    """
    if drive.knot_omegas_rad_s is not None:
        return float(np.max(np.abs(drive.knot_omegas_rad_s)))
    if drive.kind == "callable":
        raise ConfigError(f"drive: a {drive.kind} drive ({drive.description}) has no known peak "
                          "rate; give a constant, modulated or piecewise-linear drive")
    return abs(drive.omega_rad_s) * (1.0 + abs(drive.rotation_depth))


def free_jacobian(damping_rate_per_s: float) -> np.ndarray:
    """A of a free particle with gas damping gamma [1/s]: dr/dt = v, dv/dt = -gamma v."""
    a = np.zeros((6, 6))
    a[:3, 3:] = np.eye(3)
    a[3:, 3:] = -damping_rate_per_s * np.eye(3)
    return a


def oscillator_jacobian(frequencies_rad_s, damping_rate_per_s: float) -> np.ndarray:
    """A of three independent harmonic oscillators (a tweezer) with frequencies [rad/s], damping."""
    a = free_jacobian(damping_rate_per_s)
    a[3:, :3] = -np.diag(np.asarray(frequencies_rad_s, float) ** 2)
    return a


def velocity_noise(force_psd_N2_s, mass_kg: float) -> np.ndarray:
    """Q [m^2/s^3] of white force noise with two-sided PSD [N^2 s] per lab axis."""
    q = np.zeros((6, 6))
    q[3:, 3:] = np.diag(np.broadcast_to(np.asarray(force_psd_N2_s, float), (3,))) / mass_kg**2
    return q
