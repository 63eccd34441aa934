"""The stationary covariance of a linear system driven by white noise: the continuous Lyapunov equation."""

from __future__ import annotations

import numpy as np

from saddlectl.errors import SolverError

__all__ = ["stationary_covariance"]


def stationary_covariance(a: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Stationary covariance P of dx = A x dt + dw, <dw dw'> = Q dt: A P + P A' + Q = 0.

    Solved directly as the Kronecker system (I (x) A + A (x) I) vec P = -vec Q (n <= ~20), which
    stays accurate when eigenvalue pairs of A nearly cancel (lightly damped oscillators), where
    Bartels–Stewart solvers warn and perturb the problem.

    Raises
    ------
    SolverError
        If A is not Hurwitz (no stationary state).
    """
    a = np.asarray(a, float)
    n = a.shape[0]
    if np.max(np.linalg.eigvals(a).real) >= 0:
        raise SolverError("no stationary covariance: the state matrix has eigenvalues with "
                          "non-negative real part")
    eye = np.eye(n)
    vec = np.linalg.solve(np.kron(eye, a) + np.kron(a, eye), -np.asarray(q, float).reshape(-1))
    p = vec.reshape(n, n)
    return 0.5 * (p + p.T)
