"""Survival statistics with Clopper-Pearson bounds (saddlectl.verification.survival)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from saddlectl.errors import ConfigError
from saddlectl.verification.survival import (
    SurvivalEstimate,
    clopper_pearson_interval,
    clopper_pearson_lower,
    survival,
)


@pytest.mark.parametrize(("k", "n"), [(1, 10), (7, 24), (23, 24), (480, 500)])
def test_lower_bound_is_where_the_upper_tail_holds_alpha(k, n):
    """At the bound p_L, P(K >= k | p_L) = alpha (the defining equation of the exact bound)."""
    p = clopper_pearson_lower(k, n, alpha=0.05)
    assert 0 < p < k / n
    assert stats.binom.sf(k - 1, n, p) == pytest.approx(0.05, rel=1e-8)


def test_lower_bound_closed_forms_at_the_ends():
    assert clopper_pearson_lower(0, 40) == 0.0
    # k = n: P(K = n | p) = p^n = alpha
    assert clopper_pearson_lower(24, 24) == pytest.approx(0.05 ** (1 / 24), rel=1e-12)
    assert clopper_pearson_lower(24, 24, alpha=0.01) == pytest.approx(0.01 ** (1 / 24), rel=1e-12)


@pytest.mark.parametrize("p_true", [0.02, 0.3, 0.5, 0.97])
def test_interval_covers_at_least_its_level(p_true):
    """Exact coverage, summed over every outcome k of n = 60 (no sampling): Clopper-Pearson is
    conservative, so the coverage is at least 95 %."""
    n = 60
    pmf = stats.binom.pmf(np.arange(n + 1), n, p_true)
    covered = [lo <= p_true <= hi for lo, hi in (clopper_pearson_interval(k, n) for k in range(n + 1))]
    assert float(np.sum(pmf[covered])) >= 0.95


def test_interval_ends():
    assert clopper_pearson_interval(0, 30)[0] == 0.0
    assert clopper_pearson_interval(0, 30)[1] == pytest.approx(1 - 0.025 ** (1 / 30), rel=1e-12)
    assert clopper_pearson_interval(30, 30) == (pytest.approx(0.025 ** (1 / 30), rel=1e-12), 1.0)


def test_survival_of_flags():
    flags = np.array([True] * 18 + [False] * 6)
    est = survival(flags)
    assert isinstance(est, SurvivalEstimate)
    assert (est.survivors, est.n_particles, est.fraction) == (18, 24, 0.75)
    assert est.sigma == pytest.approx(math.sqrt(0.75 * 0.25 / 24), rel=1e-15)
    assert est.lower_95 == clopper_pearson_lower(18, 24)
    assert SurvivalEstimate.from_counts(18, 24) == est


@pytest.mark.parametrize(("call", "match"), [
    (lambda: clopper_pearson_lower(5, 4), "k: got 5, expected an integer in"),
    (lambda: clopper_pearson_lower(1, 0), "n: got 0, expected an integer >= 1"),
    (lambda: clopper_pearson_lower(1, 4, alpha=1.5), "alpha: got 1.5, expected a number in"),
    (lambda: clopper_pearson_interval(1, 4, alpha=0.0), "alpha: got 0"),
    (lambda: survival([]), "n: got 0"),
])
def test_bad_counts_are_refused(call, match):
    with pytest.raises(ConfigError, match=match):
        call()
