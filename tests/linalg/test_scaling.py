"""The state scale of :mod:`saddlectl.linalg.scaling` and the Van Loan blocks it scales."""

import numpy as np
from scipy.linalg import expm

from saddlectl.linalg.scaling import state_scale
from saddlectl.linalg.van_loan import van_loan


def test_state_scale_is_length_then_length_times_rate():
    np.testing.assert_array_equal(state_scale(2e-7, 3e5), [2e-7] * 3 + [2e-7 * 3e5] * 3)


def test_van_loan_of_a_scaled_oscillator_is_the_similar_exponential():
    """exp(S^-1 A S tau) = S^-1 exp(A tau) S for a diagonal S (exact up to the Pade error, ~1e-15)."""
    w = 3e5
    a = np.zeros((6, 6))
    a[:3, 3:] = np.eye(3)
    a[3:, :3] = -w**2 * np.eye(3)
    d = state_scale(1e-7, w)
    scaled = a * (d[None, :] / d[:, None])
    tau = 1.3 / w
    blocks = van_loan(scaled, np.zeros((6, 1)), tau)
    direct = expm(a * tau) * (d[None, :] / d[:, None])
    np.testing.assert_allclose(blocks.exponential, direct, rtol=0, atol=1e-14)
