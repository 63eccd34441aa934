"""The stationary covariance of dx = A x dt + dw: the continuous Lyapunov equation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import linalg

from saddlectl.errors import SolverError
from saddlectl.linalg.lyapunov import stationary_covariance


def test_matches_scipy_for_a_random_stable_system():
    rng = np.random.default_rng(3)
    a = rng.standard_normal((6, 6)) - 4.0 * np.eye(6)
    assert np.max(np.linalg.eigvals(a).real) < 0
    g = rng.standard_normal((6, 6))
    q = g @ g.T
    p = stationary_covariance(a, q)
    np.testing.assert_allclose(p, p.T, rtol=0, atol=0)
    np.testing.assert_allclose(a @ p + p @ a.T, -q, atol=1e-12 * np.linalg.norm(q))
    np.testing.assert_allclose(p, linalg.solve_continuous_lyapunov(a, -q), rtol=1e-10)


def test_lightly_damped_oscillator_has_the_equipartition_variances():
    # dx = v dt, dv = (-w^2 x - g v) dt + dW, <dW^2> = D dt: <x^2> = D / (2 g w^2), <v^2> = D / (2 g)
    w, g, d = 2 * np.pi * 1e5, 1e-3, 7.0
    a = np.array([[0.0, 1.0], [-w**2, -g]])
    p = stationary_covariance(a, np.diag([0.0, d]))
    np.testing.assert_allclose(np.diag(p), [d / (2 * g * w**2), d / (2 * g)], rtol=1e-7)


def test_refuses_a_state_matrix_that_is_not_hurwitz():
    with pytest.raises(SolverError, match="no stationary covariance"):
        stationary_covariance(np.array([[0.0, 1.0], [1.0, -1.0]]), np.eye(2))
