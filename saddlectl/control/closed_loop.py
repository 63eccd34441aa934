"""Closed-loop covariance and energies of a sampled lab-frame LQG (or any gains K_k, M_k) on its plant.

Closed loop
-----------
With the estimation error e_k = x_k - xhat_{k|k-1}, the state and the error of a sampled plant
(:class:`~saddlectl.linear.sampled.SampledLabPlant`) under u_k = -K_k xhat and the filter
gains M_k (:mod:`saddlectl.control.kalman`) evolve as z_{k+1} = F_k z_k + G_k [w_k; v_k],
z = [x; e] (:func:`closed_loop_maps`), for the two controller forms of
:mod:`saddlectl.control.sampled`:

* delay 0 (filter form, u_k = -K_k xhat_{k|k}):
  F = [[A - B K, B K (I - M C)], [0, A (I - M C)]], G = [[I, -B K M], [I, -A M]];
* delay 1 (predictor form, u_k = -K_k xhat_{k|k-1}):
  F = [[A - B K, B K], [0, A - L C]], G = [[I, 0], [I, -L]], L = A M.

:func:`closed_loop_covariance` gives the covariance of z at the sample instants (stationary
periodic, or propagated from an initial one).

Energies
--------
:func:`closed_loop_energy` reports, from a covariance at the sample instants, the mean
rotating-frame mechanical energy per axis E_i = (m/2) (|k_i| <x_i'^2> + <v_i'^2>) (the weight of
:func:`saddlectl.control.lqg.energy_weights`; k_i = |A'[3+i, i]| including the centrifugal term;
a 1-D oscillator of stiffness k_i in equilibrium at temperature T has E_i = k_B T), as an effective
temperature E_i / k_B [K] and as a number of quanta E_i / (hbar sqrt(k_i)), and the lab kinetic
temperatures m <v_i^2> / k_B [K].
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from scipy import constants as sc

from saddlectl.control.lqg import energy_weights
from saddlectl.errors import ConfigError, SolverError, SolverStatus
from saddlectl.frames import inverse_frame_transform
from saddlectl.linalg.symmetric import symmetrize
from saddlectl.linear.sampled import SampledLabPlant

__all__ = [
    "ClosedLoopCovariance",
    "ClosedLoopEnergy",
    "ClosedLoopMaps",
    "closed_loop_covariance",
    "closed_loop_energy",
    "closed_loop_maps",
]


@dataclass(frozen=True)
class ClosedLoopMaps:
    """Per-sample closed-loop maps of z = [x; e] (module docstring).

    Attributes
    ----------
    transition : ndarray (n, 12, 12)
        F_k [1, s, 1/s blocks of the lab state].
    noise_covariance : ndarray (n, 12, 12)
        G_k diag(W_d[k], V_d) G_k' [m^2, m^2/s, m^2/s^2].
    """

    transition: np.ndarray
    noise_covariance: np.ndarray


def closed_loop_maps(plant: SampledLabPlant, K, M, *, delay_samples: int = 0) -> ClosedLoopMaps:
    """Closed-loop maps z_{k+1} = F_k z_k + G_k [w_k; v_k] of the plant's stored samples.

    Parameters
    ----------
    plant : SampledLabPlant
        n stored samples (with ``V_d``).
    K : array_like (n, 3, 6)
        State-feedback gains [N/m, N s/m].
    M : array_like (n, 6, 3)
        Measurement-update gains [1, 1/s].
    delay_samples : {0, 1}
        Controller form (module docstring).

    Returns
    -------
    ClosedLoopMaps
    """
    if delay_samples not in (0, 1):
        raise ConfigError(f"delay_samples must be 0 or 1, got {delay_samples!r}")
    a_d, b_d, c = plant.A_d, plant.B_d, plant.C_d
    k_g, m_g = np.asarray(K, float), np.asarray(M, float)
    n = a_d.shape[0]
    eye = np.eye(6)
    f = np.zeros((n, 12, 12))
    g = np.zeros((n, 12, 9))
    bk = b_d @ k_g
    if delay_samples == 0:
        f[:, :6, :6] = a_d - bk
        f[:, :6, 6:] = bk @ (eye - m_g @ c)
        f[:, 6:, 6:] = a_d @ (eye - m_g @ c)
        g[:, :6, :6] = eye
        g[:, :6, 6:] = -bk @ m_g
        g[:, 6:, :6] = eye
        g[:, 6:, 6:] = -a_d @ m_g
    else:
        # u_k = -K_k xhat_{k|k-1}: the command computed at k-1 from xhat_{k|k-1}
        ell = a_d @ m_g
        f[:, :6, :6] = a_d - bk
        f[:, :6, 6:] = bk
        f[:, 6:, 6:] = a_d - ell @ c
        g[:, :6, :6] = eye
        g[:, 6:, :6] = eye
        g[:, 6:, 6:] = -ell
    noise = np.zeros((n, 9, 9))
    noise[:, :6, :6] = plant.W_d
    noise[:, 6:, 6:] = plant.V_d
    return ClosedLoopMaps(transition=f, noise_covariance=g @ noise @ np.swapaxes(g, 1, 2))


def _stein_doubling(phi: np.ndarray, acc: np.ndarray, max_iter: int = 64) -> np.ndarray:
    """Solution of S = phi S phi' + acc for a stable phi by doubling: S = sum_j phi^j acc phi'^j,
    S <- S + Phi S Phi', Phi <- Phi^2 until ||Phi^(2^j)|| < 1e-17 (quadratic convergence)."""
    s, f = acc.copy(), phi.copy()
    for _ in range(max_iter):
        s = symmetrize(s + f @ s @ f.T)
        f = f @ f
        if np.linalg.norm(f, 2) < 1e-17:
            return s
    raise SolverError("periodic closed-loop covariance: the doubling iteration did not converge "
                      "(multiplier too close to the unit circle)", status=SolverStatus.NOT_CONVERGED)


@dataclass(frozen=True)
class ClosedLoopCovariance:
    """Result of :func:`closed_loop_covariance`.

    Attributes
    ----------
    covariance : ndarray (n, 12, 12)
        Covariance of [x_k; e_k] at the stored samples [m^2, ...]; e_k = x_k - xhat_{k|k-1}.
    multipliers : ndarray of complex (12,)
        Closed-loop monodromy eigenvalues over the n samples, by decreasing modulus (periodic
        only, else empty).
    wrap_residual : float
        Relative mismatch of the covariance propagated over one period (periodic only, else NaN).
    """

    covariance: np.ndarray
    multipliers: np.ndarray
    wrap_residual: float


def closed_loop_covariance(plant: SampledLabPlant, K, M, *, delay_samples: int = 0,
                           periodic: bool = True, initial=None) -> ClosedLoopCovariance:
    """Closed-loop covariance of [x_k; e_k] at the sample instants for gains (K_k, M_k).

    Parameters
    ----------
    plant : SampledLabPlant
        The true sampled plant over the n stored samples.
    K, M : ndarray (n, 3, 6), (n, 6, 3)
        Lab-frame gains [N/m, N s/m] and [1, 1/s] (see
        :class:`~saddlectl.control.sampled.SampledLqgDesign`).
    delay_samples : {0, 1}
        Controller form.
    periodic : bool
        True: the stationary n-periodic covariance (lifted discrete Lyapunov equation over one
        period, S = Phi S Phi' + S_acc, solved by doubling in scaled units, then propagated; the
        wrap-around residual is returned). False: propagate from ``initial`` (12 x 12) at the first
        stored sample.
    initial : ndarray (12, 12), optional
        Initial covariance for ``periodic=False`` [m^2, ...] (default zero).

    Returns
    -------
    ClosedLoopCovariance

    Raises
    ------
    SolverError
        The periodic closed loop is not stable (a multiplier on or outside the unit circle).
    """
    n = plant.n_samples
    maps = closed_loop_maps(plant, K, M, delay_samples=delay_samples)
    d = plant.scales().state
    dd = np.concatenate([d, d])
    f_s = maps.transition * (1.0 / dd)[None, :, None] * dd[None, None, :]
    s_s = maps.noise_covariance / np.outer(dd, dd)[None]
    cov = np.empty((n, 12, 12))
    mult, wrap = np.array([], complex), float("nan")
    if periodic:
        phi = np.eye(12)
        acc = np.zeros((12, 12))
        for k in range(n):
            phi = f_s[k] @ phi
            acc = f_s[k] @ acc @ f_s[k].T + s_s[k]
        mult = np.linalg.eigvals(phi)
        mult = mult[np.argsort(-np.abs(mult))]
        if np.max(np.abs(mult)) >= 1.0:
            raise SolverError(f"the sampled closed loop is unstable (largest multiplier modulus "
                              f"{np.max(np.abs(mult)):.6g})", status=SolverStatus.UNSTABLE)
        cur = _stein_doubling(phi, acc)
    else:
        cur = (np.zeros((12, 12)) if initial is None
               else np.asarray(initial, float) / np.outer(dd, dd))
    start = cur
    for k in range(n):
        cov[k] = cur
        cur = symmetrize(f_s[k] @ cur @ f_s[k].T + s_s[k])
    if periodic:
        wrap = float(np.linalg.norm(cur - start) / np.linalg.norm(start))
    return ClosedLoopCovariance(covariance=cov * np.outer(dd, dd)[None], multipliers=mult,
                                wrap_residual=wrap)


@dataclass(frozen=True)
class ClosedLoopEnergy:
    """Result of :func:`closed_loop_energy` (``result["key"]`` works too, for one release).

    Attributes
    ----------
    energy_J : ndarray (3,)
        Mean rotating-frame energy per axis x', y', z' [J] (averaged over the samples).
    temperature_K : ndarray (3,)
        E_i / k_B [K].
    total_energy_J : float
        Sum of the three [J].
    total_temperature_K : float
        Sum / k_B [K].
    quanta : ndarray (3,)
        E_i / (hbar sqrt(k_i)).
    frequencies_rad_s : ndarray (3,)
        sqrt(k_i) [rad/s].
    kinetic_temperature_K : ndarray (3,)
        Lab m <v_i^2> / k_B [K].
    energy_per_sample_J : ndarray (n, 3)
        E_i at each sample [J].
    """

    energy_J: np.ndarray
    temperature_K: np.ndarray
    total_energy_J: float
    total_temperature_K: float
    quanta: np.ndarray
    frequencies_rad_s: np.ndarray
    kinetic_temperature_K: np.ndarray
    energy_per_sample_J: np.ndarray

    def __getitem__(self, key: str):
        if key not in {f.name for f in fields(self)}:
            raise KeyError(key)
        return getattr(self, key)


def closed_loop_energy(model, plant: SampledLabPlant, state_covariance) -> ClosedLoopEnergy:
    """Energies of lab-state covariances at the sample instants (see the module docstring).

    Parameters
    ----------
    model : TrapModel
    plant : SampledLabPlant
        Constant-Omega plant; gives theta_k of the covariances (its stored samples).
    state_covariance : ndarray (n, 6, 6)
        Covariance of the lab state x_k (relative to the equilibrium) at the stored samples
        [m^2, m^2/s, m^2/s^2].

    Returns
    -------
    ClosedLoopEnergy
    """
    if plant.omega_rad_s is None:
        raise ConfigError("closed_loop_energy: the rotating-frame energy needs a constant-Omega plant")
    cov = np.asarray(state_covariance, float)
    q = energy_weights(model, plant.omega_rad_s)
    t_inv = inverse_frame_transform(plant.thetas_rad[: cov.shape[0]], plant.omega_rad_s)
    rot = t_inv @ cov @ np.swapaxes(t_inv, 1, 2)
    diag = np.diagonal(rot, axis1=1, axis2=2)
    qd = np.diag(q)
    per = diag[:, :3] * qd[:3] + diag[:, 3:] * qd[3:]
    e = per.mean(axis=0)
    freq = np.sqrt(2.0 * qd[:3] / model.mass_kg)
    kin = model.mass_kg * np.diagonal(cov, axis1=1, axis2=2)[:, 3:].mean(axis=0) / sc.k
    return ClosedLoopEnergy(
        energy_J=e, temperature_K=e / sc.k, total_energy_J=float(e.sum()),
        total_temperature_K=float(e.sum() / sc.k), quanta=e / (sc.hbar * freq),
        frequencies_rad_s=freq, kinetic_temperature_K=kin, energy_per_sample_J=per)
