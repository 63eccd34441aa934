"""Symmetric parts of stacks of matrices (the one helper every covariance and Riccati routine uses)."""

from __future__ import annotations

import numpy as np


def symmetrize(a) -> np.ndarray:
    """``(A + A') / 2`` over the last two axes of ``a`` (any leading batch shape)."""
    a = np.asarray(a)
    return 0.5 * (a + np.swapaxes(a, -1, -2))
