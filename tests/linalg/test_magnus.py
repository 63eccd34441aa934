"""The one Magnus step of saddlectl (saddlectl.linalg.magnus): order, exactness, batching, structure."""

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp

from saddlectl.errors import ConfigError
from saddlectl.linalg.expm import expm_batch
from saddlectl.linalg.magnus import (
    MAGNUS4_NODES,
    MAGNUS6_NODES,
    magnus4_exponent,
    magnus6_exponent,
    magnus6_nodes,
    magnus6_step,
    transition_product,
)

RNG = np.random.default_rng(11)
A0, A1, A2 = (RNG.standard_normal((3, 3)) for _ in range(3))


def A_of_t(t):
    """A non-commuting time-varying system: [A(t), A(s)] != 0 (random A0, A1, A2)."""
    t = np.asarray(t, dtype=float)[..., None, None]
    return A0 + t * A1 + np.sin(3.0 * t) * A2


def propagate(n_steps, exponent=magnus6_exponent, nodes=MAGNUS6_NODES):
    """Phi(1, 0) from n_steps equal Magnus steps (the order-6 one through magnus6_step)."""
    h = 1.0 / n_steps
    A_nodes = A_of_t(h * np.arange(n_steps)[:, None] + h * nodes)  # (M, s, 3, 3)
    if exponent is magnus6_exponent:
        return transition_product(magnus6_step(A_nodes, h))
    return transition_product(expm_batch(exponent(A_nodes, h)))


@pytest.fixture(scope="module")
def reference():
    sol = solve_ivp(lambda t, y: (A_of_t(t) @ y.reshape(3, 3)).ravel(), (0.0, 1.0),
                    np.eye(3).ravel(), method="DOP853", rtol=1e-13, atol=1e-15)
    return sol.y[:, -1].reshape(3, 3)


def test_nodes_are_gauss_legendre():
    for nodes, s in ((MAGNUS6_NODES, 3), (MAGNUS4_NODES, 2)):
        x, _ = np.polynomial.legendre.leggauss(s)
        np.testing.assert_allclose(nodes, (x + 1) / 2, rtol=0, atol=1e-15)
    t = magnus6_nodes(np.array([0.0, 2.0]), 0.5)
    np.testing.assert_allclose(t, [0.5 * MAGNUS6_NODES, 2.0 + 0.5 * MAGNUS6_NODES], atol=1e-15)
    assert magnus6_nodes().shape == (3,)


def test_commutators_matter_for_this_system():
    assert np.abs(A_of_t(0.1) @ A_of_t(0.7) - A_of_t(0.7) @ A_of_t(0.1)).max() > 0.1


@pytest.mark.parametrize(("exponent", "nodes", "order", "grids"),
                         [(magnus6_exponent, MAGNUS6_NODES, 6, (4, 8, 16)),
                          (magnus4_exponent, MAGNUS4_NODES, 4, (8, 16, 32))])
def test_convergence_order_against_a_fine_reference(reference, exponent, nodes, order, grids):
    """Global error O(h^order): the ratio of errors at h and h/2 is 2^order (within 0.3 in log2).

    max ||A(t)||_2 = 3.7, so the coarsest grids have h ||A|| <= 0.9 (measured rates 6.05, 6.01 and
    3.97, 3.99); the finest errors (5e-9, 2e-7) stay far above the reference's (DOP853, rtol 1e-13,
    ||Phi|| = 1.5), so the rates are not polluted by it.
    """
    errs = [np.abs(propagate(n, exponent=exponent, nodes=nodes) - reference).max() for n in grids]
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(rates - order) < 0.3), (errs, rates)
    assert errs[-1] > 1e3 * 1e-13 * np.abs(reference).max()


def test_constant_A_is_exact():
    """For constant A every commutator vanishes: the step is expm(h A) to Pade/rounding accuracy."""
    A = RNG.standard_normal((5, 5))
    for h in (1e-3, 0.3, 2.0):
        step = magnus6_step(np.broadcast_to(A, (3, 5, 5)), h)
        expected = sla.expm(h * A)
        assert np.abs(step - expected).max() <= 1e-13 * np.abs(expected).max()
        np.testing.assert_array_equal(magnus6_exponent(np.broadcast_to(A, (3, 5, 5)), h), h * A)


def test_batched_equals_looped():
    """Any leading batch shape, with per-batch steps h, gives the same as one call per step."""
    Av = RNG.standard_normal((4, 5, 3, 3, 3))
    h = RNG.uniform(0.01, 0.5, size=(4, 1))  # broadcasts against the batch shape (4, 5)
    batched = magnus6_step(Av, h)
    assert batched.shape == (4, 5, 3, 3)
    for i in range(4):
        for j in range(5):
            single = magnus6_step(Av[i, j], float(h[i, 0]))
            np.testing.assert_allclose(batched[i, j], single, rtol=1e-14, atol=1e-15)
    om = magnus6_exponent(Av, h)
    np.testing.assert_allclose(om[2, 3], magnus6_exponent(Av[2, 3][None], h[2, 0])[0],
                               rtol=1e-14, atol=1e-15)


def test_hamiltonian_steps_are_symplectic():
    """exp of a Hamiltonian matrix is symplectic: Phi' J Phi = J to rounding, whatever the order."""
    n = 2
    J = np.block([[np.zeros((n, n)), np.eye(n)], [-np.eye(n), np.zeros((n, n))]])
    S = RNG.standard_normal((3, 2 * n, 2 * n))
    H = J @ (S + S.transpose(0, 2, 1))  # Hamiltonian at the three nodes
    phi = magnus6_step(H, 0.2)
    assert np.abs(phi.T @ J @ phi - J).max() < 1e-13


def test_transition_product_order():
    steps = RNG.standard_normal((2, 4, 3, 3))
    out = transition_product(steps)
    for b in range(2):
        expected = steps[b, 3] @ steps[b, 2] @ steps[b, 1] @ steps[b, 0]
        np.testing.assert_allclose(out[b], expected, rtol=1e-13)
    single = transition_product(steps[:, :1])
    single[0] = 0.0  # a copy, not a view of the input
    assert np.all(steps[0, 0] != 0.0)


def test_bad_shapes_raise_config_error():
    with pytest.raises(ConfigError, match=r"shape \(\.\.\., 3, n, n\)"):
        magnus6_exponent(np.zeros((2, 3, 3)), 0.1)  # two nodes for the sixth-order step
    with pytest.raises(ConfigError, match=r"shape \(\.\.\., 2, n, n\)"):
        magnus4_exponent(np.zeros((4, 3, 2, 3)), 0.1)
    with pytest.raises(ConfigError, match="does not broadcast"):
        magnus6_step(np.zeros((4, 3, 2, 2)), np.ones(3))
    with pytest.raises(ConfigError, match="M >= 1"):
        transition_product(np.zeros((0, 2, 2)))
