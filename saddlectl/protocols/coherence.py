"""Coherence length and purity of an expanding Gaussian state, propagated without cancellation.

An inverted potential stretches the phase-space ellipse: at an expansion factor E along x the
covariance entries of (x, p_x) grow by E^2 while the determinant of the (x, p_x) block, which sets
the coherence length xi = sqrt(2) hbar s_x / sqrt(det) and the purity, stays of order (hbar/2)^2.
From a propagated covariance the determinant is the difference of two numbers E^2 larger than
itself: at E = 1e4 from a near-ground state (variance ratio 1e8 and more) double precision leaves
no correct digit. So the determinants are propagated as states of their own:

* for each lab axis a with marginal C_a = E_a P E_a' of (x_a, v_a), splitting the rows of the
  Jacobian into the own block A_aa and the coupling to the other coordinates,
  dC_a/dt = A_aa C_a + C_a A_aa' + R_a with R_a = A_ab P_ba + (A_ab P_ba)' + Q_aa, hence exactly

      d det C_a / dt = 2 tr(A_aa) det C_a + tr(adj(C_a) R_a),

  where the large terms have cancelled analytically (R_a holds the couplings, small once the
  axes have decoupled, and the noise);
* for the whole state, d ln det P / dt = 2 tr A + tr(P^-1 Q), with the information matrix
  P^-1 propagated by its own Riccati equation d(P^-1)/dt = -A' P^-1 - P^-1 A - P^-1 Q P^-1.

Everything is in the lab frame with velocities (x, v); the canonical momentum is p = m v, so the
canonical determinant is m^2 det C_a and the purity (hbar / 2m)^3 / sqrt(det P).
:func:`propagate_coherence` integrates P, the three determinants, P^-1 and ln det P with an
adaptive Dormand-Prince 8(5,3) scheme for any Jacobian A(t) and noise Q(t); the saddle protocols,
free expansion and a tweezer whose frequency is lowered are all such A(t).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.constants as sc
from scipy import integrate

from saddlectl.errors import ConfigError, SolverError
from saddlectl.linear.gaussian import free_jacobian
from saddlectl.quantum.gaussian_states import coherence_length_from_moments


@dataclass(frozen=True)
class CoherencePropagation:
    """Second moments and quantum figures of a propagated Gaussian state (lab frame).

    Attributes
    ----------
    times_s : ndarray (n,)
    covariances : ndarray (n, 6, 6)
        Lab covariance of (r, v) [m^2, m^2/s, m^2/s^2].
    marginal_determinants : ndarray (n, 3)
        det of the (x_a, v_a) block per lab axis [m^4/s^2], propagated as a state.
    log_determinant : ndarray (n,)
        ln det P (P in SI units), propagated as a state.
    mass_kg : float
    """

    times_s: np.ndarray
    covariances: np.ndarray
    marginal_determinants: np.ndarray
    log_determinant: np.ndarray
    mass_kg: float

    @classmethod
    def from_covariances(cls, times_s, covariances, *, mass_kg: float) -> CoherencePropagation:
        """Figures of compact states, the determinants taken from the covariances directly."""
        covs = np.asarray(covariances, float)
        return cls(np.asarray(times_s, float), covs, marginal_determinants(covs),
                   np.linalg.slogdet(covs)[1], float(mass_kg))

    def position_std_m(self) -> np.ndarray:
        """(n, 3) position standard deviations [m] along lab x, y, z."""
        return np.sqrt(np.diagonal(self.covariances, axis1=1, axis2=2)[:, :3])

    def coherence_length_m(self) -> np.ndarray:
        """(n, 3) coherence lengths [m] along lab x, y, z.

        xi_a = sqrt(2) hbar s_a / sqrt(m^2 det C_a): the 1/e width of |rho(x, x')| in x - x'
        (:meth:`saddlectl.quantum.gaussian_states.GaussianState.coherence_length_m`).
        """
        return coherence_length_from_moments(self.position_std_m() ** 2,
                                             self.mass_kg**2 * self.marginal_determinants)

    def purity(self) -> np.ndarray:
        """(n,) purity Tr rho^2 = (hbar / 2m)^3 / sqrt(det P) of the three-axis state."""
        return np.exp(3.0 * math.log(sc.hbar / (2.0 * self.mass_kg)) - 0.5 * self.log_determinant)

    def axis_purity(self) -> np.ndarray:
        """(n, 3) purity (hbar / 2) / sqrt(m^2 det C_a) of each axis's reduced state."""
        return 0.5 * sc.hbar / np.sqrt(self.mass_kg**2 * self.marginal_determinants)


def _blocks(axis: int) -> tuple[list[int], list[int]]:
    own = [axis, 3 + axis]
    return own, [k for k in range(6) if k not in own]


def marginal_determinants(covariance) -> np.ndarray:
    """(..., 3) det of the (x_a, v_a) block of lab covariances (..., 6, 6), taken directly.

    Accurate for compact states only: after a large expansion use :func:`propagate_coherence`.
    """
    c = np.asarray(covariance, float)
    a = np.arange(3)
    return c[..., a, a] * c[..., a + 3, a + 3] - c[..., a, a + 3] * c[..., a + 3, a]


def axis_occupations(covariance: np.ndarray, *, mass_kg: float) -> np.ndarray:
    """(3,) thermal occupation n_a with the purity of each lab axis's reduced state (x, y, z).

    ``2 n_a + 1 = m sqrt(det C_a) / (hbar / 2)``, C_a the (x_a, v_a) block of a lab covariance
    [m^2, m^2/s, m^2/s^2] computed directly (accurate near the minimum uncertainty, not after a
    large expansion: use :func:`propagate_coherence` there).
    """
    return 0.5 * (mass_kg * np.sqrt(marginal_determinants(covariance)) / (0.5 * sc.hbar) - 1.0)


def propagate_coherence(jacobian: Callable[[float], np.ndarray], times_s, covariance0: np.ndarray, *,
                        mass_kg: float, noise: Callable[[float], np.ndarray] | np.ndarray,
                        fastest_rate_rad_s: float, breaks_s=(), rtol: float = 1e-10
                        ) -> CoherencePropagation:
    """Propagate P, the marginal determinants, P^-1 and ln det P of a linear Gaussian system.

    Parameters
    ----------
    jacobian : callable t [s] -> ndarray (6, 6)
        A(t) of d(r, v)/dt = A (r, v) + noise [1/s, 1/s^2].
    times_s : sequence of floats
        Output times [s], sorted, starting at or after 0.
    covariance0 : ndarray (6, 6)
        Lab covariance at t = 0 (positive definite: a quantum state's, zero point included).
    mass_kg : float
        Particle mass [kg].
    noise : ndarray (6, 6) or callable t -> ndarray (6, 6)
        Q(t) of dP/dt = A P + P A' + Q [m^2/s^3 in the velocity block].
    fastest_rate_rad_s : float
        Fastest rate of A(t) [rad/s] (the step is at most 1/that).
    breaks_s : sequence of floats
        Times [s] where A(t) or Q(t) jumps (the light switched off, say): the integration restarts
        there from the state just before.
    rtol : float
        Relative tolerance of the integrator (per component: each determinant is its own state).

    Returns
    -------
    CoherencePropagation
    """
    times = np.asarray(times_s, float)
    if times.ndim != 1 or times.size == 0 or np.any(np.diff(times) < 0) or times[0] < 0:
        raise ConfigError("times_s: expected sorted, non-negative times")
    p0 = 0.5 * (np.asarray(covariance0, float) + np.asarray(covariance0, float).T)
    sign, logdet0 = np.linalg.slogdet(p0)
    if sign <= 0:
        raise ConfigError("covariance0: expected a positive-definite covariance")
    if callable(noise):
        q_of = noise
    else:
        constant_q = np.asarray(noise, float)

        def q_of(t):
            return constant_q
    scale = np.sqrt(np.diag(p0))
    inv = 1.0 / scale
    det_scale = marginal_determinants(p0)
    blocks = [_blocks(a) for a in range(3)]

    def rhs(t, y):
        a = inv[:, None] * jacobian(t) * scale[None, :]
        q = inv[:, None] * q_of(t) * inv[None, :]
        p = y[:36].reshape(6, 6)
        w = y[39:75].reshape(6, 6)  # scaled P^-1
        ap = a @ p
        out = np.empty_like(y)
        out[:36] = (ap + ap.T + q).ravel()
        for k, (own, other) in enumerate(blocks):
            c = p[np.ix_(own, own)]
            coupling = a[np.ix_(own, other)] @ p[np.ix_(other, own)]
            r = coupling + coupling.T + q[np.ix_(own, own)]
            adj = np.array([[c[1, 1], -c[0, 1]], [-c[1, 0], c[0, 0]]])
            # scaled determinant: det C_a / det_scale_a, with C in scaled units times the scales
            unit = (scale[own[0]] * scale[own[1]]) ** 2 / det_scale[k]
            out[36 + k] = 2.0 * np.trace(a[np.ix_(own, own)]) * y[36 + k] + unit * np.sum(adj * r.T)
        wa = w @ a
        out[39:75] = (-(wa + wa.T) - w @ q @ w).ravel()
        out[75] = 2.0 * np.trace(a) + np.sum(w * q.T)
        return out

    y0 = np.concatenate([(inv[:, None] * p0 * inv[None, :]).ravel(), np.ones(3),
                         (scale[:, None] * np.linalg.inv(p0) * scale[None, :]).ravel(), [0.0]])
    # one integration per segment between breaks (A or Q may jump there), the state carried over
    edges = [0.0, *sorted(b for b in breaks_s if 0.0 < b < times[-1]), float(times[-1])]
    ys, y = np.empty((y0.size, times.size)), y0
    ys[:, times == 0.0] = y0[:, None]
    for a, b in itertools.pairwise(edges):
        if b <= a:
            continue
        inside = (times > a) & (times < b)
        t_eval = np.r_[times[inside], b]
        sol = integrate.solve_ivp(rhs, (a, b), y, method="DOP853", t_eval=t_eval,
                                  rtol=rtol, atol=rtol * 1e-3, max_step=1.0 / fastest_rate_rad_s)
        if not sol.success:
            raise SolverError(f"coherence propagation failed: {sol.message}")
        ys[:, inside] = sol.y[:, :-1]
        ys[:, times == b] = sol.y[:, -1:]
        y = sol.y[:, -1]
    covs = ys[:36].T.reshape(-1, 6, 6) * scale[None, :, None] * scale[None, None, :]
    # ln det of the scaled P is the propagated value; the scales add 2 sum ln s
    return CoherencePropagation(times, 0.5 * (covs + covs.transpose(0, 2, 1)),
                                ys[36:39].T * det_scale[None, :],
                                ys[75] + logdet0, float(mass_kg))


def protocol_coherence(lgm, protocol, times_s, covariance0: np.ndarray, *, noise=None,
                       noise_off=None, rtol: float = 1e-10) -> CoherencePropagation:
    """:func:`propagate_coherence` of a protocol's linear-Gaussian prediction (lab frame).

    Parameters
    ----------
    lgm : LinearGaussianModel
        The lab-frame model (:class:`saddlectl.linear.gaussian.LinearGaussianModel`).
    protocol : Protocol
        Its theta(t) sets the Jacobian; with ``light_off_s`` set the light goes off then: free
        flight with gas damping and gas noise only
        (:func:`~saddlectl.linear.gaussian.free_jacobian`, ``lgm.gas_noise``).
    times_s : sequence of floats
        Output times [s], sorted, from 0.
    covariance0 : ndarray (6, 6)
        Lab covariance at t = 0 [m^2, m^2/s, m^2/s^2].
    noise : ndarray (6, 6), optional
        Q [m^2/s^3] while the light is on (default ``lgm.noise``: gas and recoil).
    noise_off : ndarray (6, 6), optional
        Q [m^2/s^3] once the light is off (default ``lgm.gas_noise``).
    rtol : float
        Relative tolerance of the integrator.

    Returns
    -------
    CoherencePropagation
    """
    q_on = lgm.noise if noise is None else np.asarray(noise, float)
    fastest = 2 * float(np.max(protocol.omega_rad_s)) + lgm.series.rate_scale_rad_s
    release = getattr(protocol, "light_off_s", None)
    if release is None:
        return propagate_coherence(lambda t: lgm.A(protocol.theta(t)), times_s, covariance0,
                                   mass_kg=lgm.mass_kg, noise=q_on, fastest_rate_rad_s=fastest,
                                   rtol=rtol)
    free = free_jacobian(lgm.model.damping_rate_per_s)
    q_off = lgm.gas_noise if noise_off is None else np.asarray(noise_off, float)
    return propagate_coherence(
        lambda t: lgm.A(protocol.theta(t)) if t < release else free, times_s, covariance0,
        mass_kg=lgm.mass_kg, noise=lambda t: q_on if t < release else q_off,
        fastest_rate_rad_s=fastest, breaks_s=[release], rtol=rtol)


def lowered_frequency_ratio(t, *, final_ratio: float, rate_per_s: float):
    """r(t) = max(1 - rate t, final_ratio): the tweezer frequency / its initial one (dimensionless)."""
    if not 0 < final_ratio <= 1:
        raise ConfigError(f"final_ratio: got {final_ratio!r}, expected within (0, 1]")
    return np.maximum(1.0 - rate_per_s * np.asarray(t, float), final_ratio)
