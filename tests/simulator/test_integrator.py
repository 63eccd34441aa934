"""Strong and weak convergence of the SRA steppers on an exactly solvable linear SDE.

dX = (A X + e_4 F0 cos(theta(t))) dt + Sigma dW with theta = nu t: three coupled damped oscillators
with an explicitly time-dependent force. The exact solution for the *same* Brownian path is built
on the finest grid from exactly sampled (dW, I_(1,0), integral of e^{A(h-s)} Sigma dW) triples
(Van Loan's matrix exponential for their joint covariance) and aggregated to the coarser grids.
"""

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm

from saddlectl.simulator import kernels

OMEGA2 = np.array([1.0, 2.0, 0.5])
GAMMA = 0.3
COUPLING = 0.4
F0, NU = 0.7, 1.3
SIGMA = np.array([0.5, 0.3, 0.4])
T_END = 4.0


def drift_matrix():
    a = np.zeros((6, 6))
    a[:3, 3:] = np.eye(3)
    a[3:, :3] = -np.diag(OMEGA2)
    a[3, 4] = a[4, 3] = COUPLING
    a[3:, 3:] = -GAMMA * np.eye(3)
    return a


def plant():
    s = ca.SX.sym("s", 6)
    th = ca.SX.sym("th")
    f = ca.SX.sym("f", 3)
    rhs = ca.DM(drift_matrix()) @ s + ca.vertcat(0, 0, 0, F0 * ca.cos(th) + f[0], f[1], f[2])
    return ca.Function("test_plant", [s, th, f], [rhs])


def exact_triples(rng, n_paths, n_fine, h):
    """Exact joint samples of (dW, I10, J) per fine step: shapes (n_fine, n_paths, 3 / 3 / 6)."""
    a = drift_matrix()
    m = np.zeros((12, 12))  # state (W, I, Xn)
    m[3:6, 0:3] = np.eye(3)
    m[6:, 6:] = a
    ell = np.zeros((12, 3))
    ell[0:3] = np.eye(3)
    ell[9:12] = np.diag(SIGMA)
    van_loan = expm(np.block([[-m, ell @ ell.T], [np.zeros((12, 12)), m.T]]) * h)
    phi = van_loan[12:, 12:].T
    cov = phi @ van_loan[:12, 12:]
    cov = 0.5 * (cov + cov.T)
    values, vectors = np.linalg.eigh(cov)  # PSD square root (nearly singular for small h)
    root = vectors * np.sqrt(np.clip(values, 0.0, None))
    z = rng.standard_normal((n_fine, n_paths, 12)) @ root.T
    return z[..., 0:3], z[..., 3:6], z[..., 6:12]


def aggregate(dw, i10, jn, h_fine, factor):
    """Increments over `factor` fine steps."""
    a_h = expm(drift_matrix() * h_fine)
    n_fine = dw.shape[0]
    out_dw, out_i, out_j = [], [], []
    for start in range(0, n_fine, factor):
        w = np.zeros_like(dw[0])
        i = np.zeros_like(i10[0])
        j = np.zeros_like(jn[0])
        for k in range(start, start + factor):
            i = i + i10[k] + w * h_fine
            w = w + dw[k]
            j = j @ a_h.T + jn[k]
        out_dw.append(w)
        out_i.append(i)
        out_j.append(j)
    return np.array(out_dw), np.array(out_i), np.array(out_j)


def exact_deterministic(x0, t):
    """e^{At} x0 plus the response to F0 cos(nu t), via the augmented linear system."""
    aug = np.zeros((8, 8))
    aug[:6, :6] = drift_matrix()
    aug[3, 6] = F0
    aug[6, 7], aug[7, 6] = -NU, NU  # (cos, sin)' = nu (-sin, cos)
    z0 = np.concatenate([x0, [1.0, 0.0]])
    return (expm(aug * t) @ z0)[:6]


def integrate(tableau, x0, dw, i10, h):
    n_steps, n_paths = dw.shape[:2]
    g1 = dw / np.sqrt(h)
    g2 = np.sqrt(3.0) * (2 * (i10 / h) / np.sqrt(h) - g1)
    noise = np.ascontiguousarray(np.stack([g1, g2], axis=2))
    run = kernels.stepper(plant(), tableau)
    states = np.tile(x0, (n_paths, 1))
    thetas = NU * h * (np.arange(n_steps)[:, None] + np.asarray(tableau.c0)[None, :])
    saved = np.zeros((1, n_paths, 6))
    run(states, np.ones(n_paths, np.bool_), np.full(n_paths, -1, np.int64), 0, n_steps, h,
        kernels.drive_inputs(thetas), np.zeros((n_paths, 3)), SIGMA.copy(),
        np.zeros((n_paths, 2), np.uint64), np.zeros(3), 1e300, n_steps + 1, saved, 0, brownian=noise)
    return states


def order(hs, errors):
    return np.polyfit(np.log(hs), np.log(errors), 1)[0]


@pytest.fixture(scope="module")
def paths():
    rng = np.random.default_rng(20261212)
    n_fine, n_paths = 128, 2000
    h_fine = T_END / n_fine
    dw, i10, jn = exact_triples(rng, n_paths, n_fine, h_fine)
    x0 = np.array([0.3, -0.2, 0.1, 0.0, 0.2, -0.1])
    exact = exact_deterministic(x0, T_END) + aggregate(dw, i10, jn, h_fine, n_fine)[2][0]
    return x0, dw, i10, jn, h_fine, exact


@pytest.mark.parametrize("tableau", [kernels.SRA1, kernels.SRA3], ids=lambda t: t.name)
def test_strong_and_weak_orders(paths, tableau):
    x0, dw, i10, jn, h_fine, exact = paths
    factors = [16, 8, 4, 2]
    hs, strong, weak = [], [], []
    for factor in factors:
        cdw, ci10, _ = aggregate(dw, i10, jn, h_fine, factor)
        h = h_fine * factor
        x = integrate(tableau, x0, cdw, ci10, h)
        hs.append(h)
        strong.append(np.sqrt(np.mean(np.sum((x - exact) ** 2, axis=1))))
        # weak error of the second moments, with common random numbers (same paths)
        weak.append(np.abs(np.mean(x**2, axis=0) - np.mean(exact**2, axis=0)).max()
                    + np.abs(np.mean(x, axis=0) - np.mean(exact, axis=0)).max())
    strong_order = order(hs, strong)
    weak_order = order(hs, weak)
    print(tableau.name, "strong", strong, strong_order, "weak", weak, weak_order)
    # For linear drift the leading neglected stochastic term is of global order 2, so the measured
    # strong order (2.0) exceeds the guaranteed 1.5: assert the guarantee.
    assert strong_order > tableau.strong_order - 0.1
    assert weak_order > tableau.weak_order - 0.2
