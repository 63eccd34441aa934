"""Exact sample paths of the linear plant: one Van Loan step per sample, at any sample rate.

The linear plant (the simulator's ``plant="linear"``: ds = J(theta(t)) s dt + B F dt + dW, lab
frame, about the equilibrium) has the exact sampled form of
:func:`~saddlectl.linear.sampled.sampled_lab_plant`, s_{k+1} = A_d[k] s_k + B_d[k] F_k +
w_k with Cov(w_k) = W_d[k] (exact on samples where Omega is constant: the rotating-frame Van Loan
blocks; composed exact pieces elsewhere). Drawing w_k gives sample paths with the exact
distribution at the sample times, whatever the sample period: no integrator step to choose.
"""

from __future__ import annotations

import numpy as np

from saddlectl.errors import ConfigError
from saddlectl.linear.sampled import sampled_lab_plant


def _noise_factors(w_d: np.ndarray) -> np.ndarray:
    """Square roots L (n, 6, 6) with L L' = W_d of positive semidefinite covariances."""
    values, vectors = np.linalg.eigh(0.5 * (w_d + np.swapaxes(w_d, 1, 2)))
    return vectors * np.sqrt(np.clip(values, 0.0, None))[:, None, :]


def exact_linear_paths(lgm, protocol, sample_rate_hz: float, n_samples: int, initial, *,
                       seed: int, forces=None) -> tuple[np.ndarray, np.ndarray]:
    """Sample paths of the linear plant at the samples t_k = k / fs, k = 0 .. n_samples.

    Parameters
    ----------
    lgm : LinearGaussianModel
        The lab-frame linear model (thermal and recoil force noise).
    protocol : Protocol
        Omega(t) (a constant rate: two knots with the same Omega).
    sample_rate_hz : float
        fs [Hz]: any rate (the samples are exact).
    n_samples : int
        Number of samples to advance.
    initial : ndarray (n, 6)
        Lab states at t = 0 [m, m/s] (absolute; the equilibrium is subtracted).
    seed : int
        Seed of the noise.
    forces : ndarray (n_samples, n, 3), optional
        Lab forces [N] held over each sample.

    Returns
    -------
    times_s : ndarray (n_samples + 1,)
    states : ndarray (n_samples + 1, n, 6)
        Lab states [m, m/s] (absolute).
    """
    n_samples = int(n_samples)
    if n_samples < 1:
        raise ConfigError(f"n_samples: got {n_samples!r}, expected >= 1")
    initial = np.atleast_2d(np.asarray(initial, float))
    if initial.shape[1:] != (6,):
        raise ConfigError(f"initial: expected shape (n, 6), got {initial.shape}")
    n = initial.shape[0]
    if forces is not None:
        forces = np.asarray(forces, float)
        if forces.shape != (n_samples, n, 3):
            raise ConfigError(f"forces: expected shape ({n_samples}, {n}, 3), got {forces.shape}")
    plant = sampled_lab_plant(lgm, protocol.drive, sample_rate_hz, n_samples,
                              measurement_psd=np.ones(3))  # V_d unused here
    roots = _noise_factors(plant.W_d)
    rng = np.random.default_rng(seed)
    eq = np.asarray(lgm.equilibrium, float)
    x = initial - eq
    out = np.empty((n_samples + 1, n, 6))
    out[0] = x
    for k in range(n_samples):
        x = x @ plant.A_d[k].T + rng.standard_normal((n, 6)) @ roots[k].T
        if forces is not None:
            x = x + forces[k] @ plant.B_d[k].T
        out[k + 1] = x
    return np.arange(n_samples + 1) / float(sample_rate_hz), out + eq
