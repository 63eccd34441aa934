"""The one sampler of Gaussian vectors from a covariance (exact for singular PSD covariances).

:func:`gaussian_samples` draws ``x = mean + L z`` with ``z`` standard normal and ``L L' = C``, the
square root taken from the symmetric eigendecomposition of the *balanced* covariance
``C / (s s')`` (``s`` the per-coordinate scale, by default the standard deviations): positions in
metres and velocities in m/s, or states and estimation errors, then have eigenvalues of order one,
and a rank-deficient covariance (a pure state, a noise that drives three of six coordinates) is
sampled exactly, with no jitter added to its diagonal. The random stream is one
``standard_normal((n, dim))`` draw of a :class:`numpy.random.Generator` built from the seed (an
int, a :class:`numpy.random.SeedSequence` -- e.g. one spawned child per point -- or a Generator),
so the same seed gives the same samples on any worker.
"""

from __future__ import annotations

import numpy as np

from saddlectl.errors import ConfigError
from saddlectl.linalg.symmetric import symmetrize

__all__ = ["gaussian_samples", "sqrt_factor"]

#: eigenvalues of the balanced covariance below -TOLERANCE * max(1, largest) refuse the matrix
NEGATIVE_TOLERANCE = 1e-8


def _generator(seed) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, np.random.SeedSequence):
        return np.random.default_rng(seed)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ConfigError(f"seed: got {seed!r}, expected an integer >= 0, a "
                          "numpy.random.SeedSequence or a numpy.random.Generator")
    return np.random.default_rng(int(seed))


def sqrt_factor(covariance, *, scale=None) -> tuple[np.ndarray, np.ndarray]:
    """A square root of a positive semidefinite covariance, in balanced coordinates.

    Parameters
    ----------
    covariance : array_like (d, d)
        Symmetric positive semidefinite covariance (any units per coordinate; it is symmetrised).
    scale : array_like (d,), optional
        Per-coordinate scale ``s`` (same units as the coordinates) of the balancing
        ``C / (s s')``; default the standard deviations ``sqrt(diag C)`` (1 where a variance is 0).

    Returns
    -------
    root : ndarray (d, d)
        ``R`` with ``R R' = C / (s s')`` (dimensionless).
    scale : ndarray (d,)
        ``s``: ``C = (s R)(s R)'``, i.e. ``x = (z @ R.T) * s`` has covariance ``C``.

    Raises
    ------
    ConfigError
        ``covariance`` is not a finite square matrix, or has a negative eigenvalue beyond rounding
        (``NEGATIVE_TOLERANCE`` relative to the largest of the balanced matrix), or ``scale`` has
        the wrong shape or a non-positive entry.
    """
    cov = np.asarray(covariance, float)
    if cov.ndim != 2 or cov.shape[0] != cov.shape[1] or not np.all(np.isfinite(cov)):
        raise ConfigError(f"covariance: expected a finite square (d, d) matrix, got shape {cov.shape}")
    if scale is None:
        var = np.diag(cov)
        s = np.sqrt(np.where(var > 0, var, 1.0))
    else:
        s = np.asarray(scale, float)
        if s.shape != (cov.shape[0],) or not np.all(s > 0):
            raise ConfigError(f"scale: expected {cov.shape[0]} positive values, got "
                              f"{np.asarray(scale).tolist()}")
    values, vectors = np.linalg.eigh(symmetrize(cov / np.outer(s, s)))
    if values.size and values[0] < -NEGATIVE_TOLERANCE * max(1.0, float(values[-1])):
        raise ConfigError(f"covariance: not positive semidefinite (balanced eigenvalue "
                          f"{values[0]:.3g} of largest {values[-1]:.3g}); expected a covariance")
    return vectors * np.sqrt(np.clip(values, 0.0, None)), s


def gaussian_samples(covariance, n: int, *, seed, mean=None, scale=None) -> np.ndarray:
    """``n`` samples of ``N(mean, covariance)``, exact for a singular positive semidefinite covariance.

    Parameters
    ----------
    covariance : array_like (d, d)
        Covariance of the samples (the units of the coordinates squared, e.g. m^2 and m^2/s^2).
    n : int
        Number of samples (>= 0).
    seed : int, numpy.random.SeedSequence or numpy.random.Generator
        Randomness: one ``standard_normal((n, d))`` draw from it (a Generator is advanced).
    mean : array_like (d,), optional
        Mean (default zero), in the units of the coordinates.
    scale : array_like (d,), optional
        Balancing scale of :func:`sqrt_factor` (default the standard deviations); it changes the
        samples only by rounding.

    Returns
    -------
    ndarray (n, d)
        ``mean + (z @ R.T) * s`` with ``z`` standard normal (:func:`sqrt_factor`).

    Raises
    ------
    ConfigError
        A bad covariance, scale, mean, ``n`` or seed (one line naming it).
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
        raise ConfigError(f"n: got {n!r}, expected an integer >= 0")
    root, s = sqrt_factor(covariance, scale=scale)
    rng = _generator(seed)
    samples = (rng.standard_normal((int(n), root.shape[0])) @ root.T) * s
    if mean is not None:
        m = np.asarray(mean, float)
        if m.shape != (root.shape[0],):
            raise ConfigError(f"mean: expected shape ({root.shape[0]},), got {m.shape}")
        samples = samples + m
    return samples
