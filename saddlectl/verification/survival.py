"""Survival of a simulated ensemble: the surviving fraction, its standard error, Clopper-Pearson bounds.

A Monte Carlo check counts the particles that survive (stay trapped, are recaptured, stay near the
equilibrium...) out of ``n``. The fraction k / n is a binomial estimate: its standard error is
sqrt(p (1 - p) / n) and its exact (Clopper-Pearson) confidence bounds follow from the beta
distribution, which stay meaningful at k = 0 and k = n, where the standard error vanishes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from saddlectl.errors import ConfigError, show_value

__all__ = ["SurvivalEstimate", "clopper_pearson_interval", "clopper_pearson_lower", "survival"]


def _check_counts(k: int, n: int) -> None:
    if not (isinstance(n, int | np.integer) and n >= 1):
        raise ConfigError(f"n: got {show_value(n)}, expected an integer >= 1 (the ensemble size)")
    if not (isinstance(k, int | np.integer) and 0 <= k <= n):
        raise ConfigError(f"k: got {show_value(k)}, expected an integer in [0, n = {n}]")


def _check_alpha(alpha: float) -> None:
    if not 0 < alpha < 1:
        raise ConfigError(f"alpha: got {show_value(alpha)}, expected a number in (0, 1) (1 - the "
                          "confidence level)")


def clopper_pearson_lower(k: int, n: int, *, alpha: float = 0.05) -> float:
    """One-sided Clopper-Pearson lower bound [1] of a binomial fraction k / n.

    Parameters
    ----------
    k : int
        Successes (survivors), 0 <= k <= n.
    n : int
        Trials (the ensemble size), n >= 1.
    alpha : float
        1 - the one-sided confidence level, in (0, 1) (0.05: a 95 % lower bound).

    Returns
    -------
    float
        The p at which P(K >= k | p) = alpha: the ``alpha`` quantile of Beta(k, n - k + 1); 0 for
        k = 0 and alpha^(1/n) for k = n.

    Raises
    ------
    ConfigError
        ``k`` or ``n`` not counts, or ``alpha`` outside (0, 1).
    """
    _check_counts(k, n)
    _check_alpha(alpha)
    return float(stats.beta.ppf(alpha, k, n - k + 1)) if k > 0 else 0.0


def clopper_pearson_interval(k: int, n: int, *, alpha: float = 0.05) -> tuple[float, float]:
    """Two-sided Clopper-Pearson interval [1] of a binomial fraction k / n.

    Parameters
    ----------
    k, n : int
        Successes and trials, 0 <= k <= n, n >= 1.
    alpha : float
        1 - the two-sided confidence level, in (0, 1): each tail holds ``alpha / 2``.

    Returns
    -------
    (float, float)
        Lower and upper bounds (0 for k = 0, 1 for k = n).

    Raises
    ------
    ConfigError
        As :func:`clopper_pearson_lower`.
    """
    _check_counts(k, n)
    _check_alpha(alpha)
    tail = 0.5 * alpha
    lower = float(stats.beta.ppf(tail, k, n - k + 1)) if k > 0 else 0.0
    upper = float(stats.beta.ppf(1.0 - tail, k + 1, n - k)) if k < n else 1.0
    return lower, upper


@dataclass(frozen=True)
class SurvivalEstimate:
    """The survival statistic of an ensemble (see :func:`survival`).

    Attributes
    ----------
    survivors : int
        Particles that survived.
    n_particles : int
        Ensemble size.
    fraction : float
        ``survivors / n_particles`` [1].
    sigma : float
        Binomial standard error sqrt(p (1 - p) / n) [1] (0 at p = 0 or 1: use the bounds there).
    lower_95 : float
        One-sided 95 % Clopper-Pearson lower bound [1].
    """

    survivors: int
    n_particles: int
    fraction: float
    sigma: float
    lower_95: float

    @classmethod
    def from_counts(cls, survivors: int, n_particles: int) -> SurvivalEstimate:
        """The estimate of ``survivors`` out of ``n_particles`` (counts; :class:`ConfigError` if not)."""
        _check_counts(survivors, n_particles)
        k, n = int(survivors), int(n_particles)
        p = k / n
        return cls(k, n, float(p), float(math.sqrt(max(p * (1 - p), 0) / n)),
                   clopper_pearson_lower(k, n))


def survival(survived) -> SurvivalEstimate:
    """Survival fraction of an ensemble with its standard error and 95 % lower bound.

    Parameters
    ----------
    survived : array_like of bool
        (n,) one flag per particle (True: survived), n >= 1.

    Returns
    -------
    SurvivalEstimate

    Raises
    ------
    ConfigError
        An empty ensemble.
    """
    flags = np.asarray(survived, dtype=bool).ravel()
    return SurvivalEstimate.from_counts(int(np.count_nonzero(flags)), int(flags.size))
