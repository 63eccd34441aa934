"""Tests of the periodic (product) Schur decomposition, saddlectl.linalg.periodic_schur."""


import numpy as np
import pytest
import scipy.linalg as sla

from saddlectl.errors import ConfigError, SaddlectlError
from saddlectl.linalg.periodic_schur import (
    PeriodicSchur,
    invariant_subspace,
    periodic_eigvals,
    periodic_hessenberg,
    periodic_schur,
    reorder_periodic_schur,
)

EPS = np.finfo(float).eps


def explicit_product(A):
    M = np.eye(A.shape[1])
    for a in A:
        M = a @ M
    return M


def random_orthogonal(rng, n):
    q, r = np.linalg.qr(rng.standard_normal((n, n)))
    return q * np.sign(np.diag(r))


def assert_schur_form(A, ps, tol=1e-13):
    """T[k] = Q[k+1]^T A[k] Q[k], Q orthogonal, T triangular / quasi-triangular."""
    K, n, _ = A.shape
    assert ps.T.shape == (K, n, n) and ps.Q.shape == (K, n, n)
    eye = np.eye(n)
    for k in range(K):
        Qk, Qk1 = ps.Q[k], ps.Q[(k + 1) % K]
        assert np.abs(Qk.T @ Qk - eye).max() < tol * n
        resid = np.abs(Qk1.T @ A[k] @ Qk - ps.T[k]).max()
        assert resid <= tol * n * np.abs(A[k]).max()
        if k < K - 1:
            assert np.all(np.tril(ps.T[k], -1) == 0.0)
    H = ps.T[K - 1]
    assert np.all(np.tril(H, -2) == 0.0)
    # subdiagonal of the quasi-triangular factor is nonzero only inside 2x2 blocks
    sub = np.diagonal(H, -1).copy()
    for r, m in zip(ps.block_starts, ps.block_sizes, strict=True):
        if m == 2:
            sub[r] = 0.0
    assert np.all(sub == 0.0)
    assert ps.block_sizes.sum() == n


def assert_invariant(A, U, tol=1e-12):
    """A[k] U[k] lies in span U[k+1] for every k (relative to ||A[k]||)."""
    K = A.shape[0]
    for k in range(K):
        Un = U[(k + 1) % K]
        W = A[k] @ U[k]
        res = np.linalg.norm(W - Un @ (Un.T @ W)) / np.linalg.norm(A[k], 2)
        assert res < tol, (k, res)
        assert np.abs(U[k].T @ U[k] - np.eye(U.shape[2])).max() < tol


# --------------------------------------------------------------------------------------------
# decomposition


@pytest.mark.parametrize(
    ("K", "n", "seed"), [(1, 6, 0), (2, 5, 1), (3, 6, 2), (7, 8, 3), (4, 12, 4)]
)
def test_random_products_match_explicit_eigenvalues(K, n, seed):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((K, n, n))
    ps = periodic_schur(A)
    assert_schur_form(A, ps)
    M = explicit_product(A)
    ref = np.linalg.eigvals(M)
    got = ps.eigenvalues
    # match every reference eigenvalue to its nearest computed one (product is well conditioned)
    scale = np.abs(ref).max()
    for lam in ref:
        assert np.min(np.abs(got - lam)) < 1e-11 * scale
    # conjugate pairs come with positive argument first, the 2x2 blocks hold complex pairs
    for r, m in zip(ps.block_starts, ps.block_sizes, strict=True):
        if m == 2:
            assert ps.arg[r] > 0 and ps.arg[r + 1] == -ps.arg[r]
            assert ps.log_abs[r] == ps.log_abs[r + 1]
    logdet = np.sum(np.linalg.slogdet(A)[1])  # log|det M| without forming M
    assert abs(np.sum(ps.log_abs) - logdet) < 1e-12 * max(1.0, abs(logdet)) * n


def test_single_factor_is_the_real_schur_form():
    rng = np.random.default_rng(11)
    A = rng.standard_normal((7, 7))
    ps = periodic_schur(A)  # a single (n, n) matrix is accepted as K = 1
    assert ps.K == 1
    assert_schur_form(A[None], ps)
    ref = np.sort_complex(sla.eigvals(A))
    assert np.allclose(np.sort_complex(ps.eigenvalues), ref, rtol=1e-12, atol=1e-12)


def test_known_spectrum_far_outside_floating_point_range():
    """A[k] = Z[k+1] R[k] Z[k]^T with triangular R[k]: the product's eigenvalues are exactly
    prod_k R[k][i, i], here with log-moduli from -4000 to +3000 (the product over/underflows)."""
    rng = np.random.default_rng(7)
    K, n = 2000, 6
    rates = np.array([1.5, 0.8, 0.0, -0.4, -1.1, -2.0])  # log-modulus per factor
    R = np.triu(rng.standard_normal((K, n, n)))
    diag = np.exp(rates + 0.1 * rng.standard_normal((K, n))) * rng.choice([-1.0, 1.0], (K, n))
    R[:, np.arange(n), np.arange(n)] = diag
    Z = np.stack([random_orthogonal(rng, n) for _ in range(K)])
    A = np.matmul(np.matmul(np.roll(Z, -1, axis=0), R), Z.transpose(0, 2, 1))
    ref_log = np.sum(np.log(np.abs(diag)), axis=0)
    ref_sign = np.prod(np.sign(diag), axis=0)
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        M = explicit_product(A)
    assert not np.all(np.isfinite(M)) or np.abs(M).max() > 1e300  # the direct product is useless
    ps = periodic_schur(A)
    assert_schur_form(A, ps, tol=1e-12)
    assert np.all(ps.block_sizes == 1)
    order = np.argsort(ps.log_abs)
    ref_order = np.argsort(ref_log)
    assert np.allclose(ps.log_abs[order], ref_log[ref_order], rtol=1e-10, atol=0)
    got_sign = np.where(ps.arg == 0.0, 1.0, -1.0)
    assert np.all(got_sign[order] == ref_sign[ref_order])
    assert ps.arg[order].tolist() == np.where(ref_sign[ref_order] > 0, 0.0, np.pi).tolist()
    rep = ps.representable
    assert not rep.all()
    assert np.all(ps.eigenvalues[ps.log_abs < -745] == 0)


def test_known_complex_pairs_with_huge_modulus():
    """One factor carries rotations; the others are scalar on the 2x2 blocks: exact eigenvalues
    alpha * r * exp(+-i theta) with log|.| = 700 and -1500."""
    rng = np.random.default_rng(3)
    K, n = 300, 5
    R = np.triu(rng.standard_normal((K, n, n)))
    # blocks (0,1) and (2,3) scalar multiples of I in factors 0..K-2, diagonal entry 4 free
    a1 = np.exp(700.0 / K) * np.ones(K)
    a2 = np.exp(-1500.0 / K) * np.ones(K)
    R[:, 0, 0] = R[:, 1, 1] = a1
    R[:, 0, 1] = 0.0
    R[:, 2, 2] = R[:, 3, 3] = a2
    R[:, 2, 3] = 0.0
    R[:, 4, 4] = -np.exp(0.3)
    th1, th2 = 0.7, 2.9
    R[-1, 0:2, 0:2] = a1[-1] * np.array([[np.cos(th1), -np.sin(th1)], [np.sin(th1), np.cos(th1)]])
    R[-1, 2:4, 2:4] = a2[-1] * np.array([[np.cos(th2), -np.sin(th2)], [np.sin(th2), np.cos(th2)]])
    Z = np.stack([random_orthogonal(rng, n) for _ in range(K)])
    A = np.matmul(np.matmul(np.roll(Z, -1, axis=0), R), Z.transpose(0, 2, 1))
    ps = periodic_schur(A)
    assert_schur_form(A, ps, tol=1e-12)
    assert sorted(ps.block_sizes.tolist()) == [1, 2, 2]
    got = sorted(zip(ps.log_abs.tolist(), ps.arg.tolist(), strict=True))
    ref = sorted(
        [(700.0, th1), (700.0, -th1), (-1500.0, th2), (-1500.0, -th2), (0.3 * K, 0.0)]
    )  # (-1)**K = +1
    for (lg, ag), (lr, ar) in zip(got, ref, strict=True):
        assert abs(lg - lr) <= 1e-10 * abs(lr)
        assert abs(ag - ar) <= 1e-9


def test_badly_scaled_factors_match_scaled_explicit_product():
    """Factors scaled by 10**(+-150): eigenvalues are prod(c_k) times those of the unscaled
    (well conditioned) product, which the scaled explicit product cannot represent."""
    rng = np.random.default_rng(21)
    K, n = 6, 5
    B = rng.standard_normal((K, n, n))
    logc = rng.uniform(-150, 150, K) * np.log(10.0)
    logc[0] = 200 * np.log(10.0)  # make the scaled product overflow
    A = B * np.exp(logc)[:, None, None]
    ref = np.linalg.eigvals(explicit_product(B))
    ref_log = np.sort(np.log(np.abs(ref)) + logc.sum())
    ps = periodic_schur(A)
    assert_schur_form(A, ps)
    assert np.allclose(np.sort(ps.log_abs), ref_log, rtol=0, atol=1e-11 * np.abs(ref_log).max())
    got_args = np.sort(ps.arg)
    assert np.allclose(got_args, np.sort(np.angle(ref)), atol=1e-10)


def test_long_random_product_against_mpmath():
    mp = pytest.importorskip("mpmath")
    rng = np.random.default_rng(5)
    K, n = 200, 3
    A = rng.standard_normal((K, n, n))
    ps = periodic_schur(A)
    assert_schur_form(A, ps)
    with mp.workdps(200):  # eigenvalue spread ~ exp(220): 200 digits are plenty
        M = mp.eye(n)
        for a in A:
            M = mp.matrix(a.tolist()) * M
        ev = mp.eig(M, left=False, right=False)
        ref = np.sort([float(mp.log(abs(e))) for e in ev])
    assert ref[-1] - ref[0] > 150  # explicit double product loses the small eigenvalues
    assert np.allclose(np.sort(ps.log_abs), ref, rtol=1e-13, atol=1e-11)


def test_hessenberg_reduction():
    rng = np.random.default_rng(8)
    A = rng.standard_normal((9, 6, 6)) * np.logspace(-30, 30, 9)[:, None, None]
    H, Q = periodic_hessenberg(A)
    for k in range(9):
        assert np.abs(Q[(k + 1) % 9].T @ A[k] @ Q[k] - H[k]).max() < 1e-14 * np.abs(A[k]).max()
        assert np.abs(Q[k].T @ Q[k] - np.eye(6)).max() < 1e-14
        lower = np.tril(H[k], -1 if k < 8 else -2)
        assert np.all(lower == 0.0)


def test_periodic_eigvals_and_small_sizes():
    la, ar = periodic_eigvals(np.array([[[2.0]], [[-3.0]], [[0.5]]]))
    assert np.allclose(la, [np.log(3.0)], rtol=1e-15) and ar[0] == np.pi
    # n = 2 rotation: product of K rotations by theta/K
    K, th = 50, 1.2
    c, s = np.cos(th / K), np.sin(th / K)
    A = np.tile(np.array([[c, -s], [s, c]]) * 1.1, (K, 1, 1))
    ps = periodic_schur(A)
    assert ps.block_sizes.tolist() == [2]
    assert np.allclose(ps.log_abs, K * np.log(1.1), rtol=1e-13)
    assert np.allclose(ps.arg, [th, -th], atol=1e-12)
    # zero eigenvalue from a singular factor
    A = np.random.default_rng(0).standard_normal((4, 3, 3))
    A[2, :, 0] = 0.0
    ps = periodic_schur(A)
    assert np.sum(np.isneginf(ps.log_abs) | (ps.log_abs < -30)) == 1


# --------------------------------------------------------------------------------------------
# reordering / invariant subspaces


@pytest.mark.parametrize(("K", "n", "seed"), [(1, 6, 0), (3, 6, 12), (40, 8, 13), (500, 5, 14)])
def test_reorder_inside_unit_circle_gives_invariant_subspace(K, n, seed):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((K, n, n))
    # rescale so that the unit circle passes through the middle gap of the moduli
    la = np.unique(np.round(periodic_schur(A).log_abs, 9))
    mid = len(la) // 2
    A *= np.exp(-0.5 * (la[mid - 1] + la[mid]) / K)
    ps = periodic_schur(A)
    U, pr = invariant_subspace(ps, "inside")
    s = pr.n_selected
    assert s == int(np.sum(ps.log_abs < 0))
    assert 0 < s < n
    assert U.shape == (K, n, s)
    assert_schur_form(A, pr, tol=5e-13)
    assert np.all(pr.log_abs[:s] < 0) and np.all(pr.log_abs[s:] >= 0)
    # eigenvalues are preserved by the reordering
    assert np.allclose(np.sort(pr.log_abs), np.sort(ps.log_abs), rtol=1e-10, atol=1e-10)
    assert_invariant(A, U)
    # and for K small the subspace at position 0 is invariant under the explicit product
    if K <= 3:
        M = explicit_product(A)
        W = M @ U[0]
        assert np.linalg.norm(W - U[0] @ (U[0].T @ W)) < 1e-12 * np.linalg.norm(M)
    # the input was not modified
    assert ps.n_selected is None


def test_reorder_moves_complex_pairs_and_respects_masks():
    rng = np.random.default_rng(1)
    A = rng.standard_normal((5, 7, 7))
    ps = periodic_schur(A)
    assert 2 in ps.block_sizes.tolist()
    # select the last block (whatever its size) to the top
    mask = np.zeros(7, dtype=bool)
    r, m = ps.block_starts[-1], ps.block_sizes[-1]
    mask[r : r + m] = True
    pr = reorder_periodic_schur(ps, mask)
    assert pr.n_selected == m
    assert np.allclose(np.sort(pr.log_abs[:m]), np.sort(ps.log_abs[r : r + m]), rtol=1e-11)
    assert np.allclose(np.sort(pr.arg[:m]), np.sort(ps.arg[r : r + m]), atol=1e-11)
    assert_schur_form(A, pr)
    assert_invariant(A, pr.subspace(m))
    # a complex pair is moved as a whole even if only one of its eigenvalues is selected
    r2 = int(ps.block_starts[ps.block_sizes == 2][-1])
    mask = np.zeros(7, dtype=bool)
    mask[r2 + 1] = True
    pr = reorder_periodic_schur(ps, mask)
    assert pr.n_selected == 2 and pr.block_sizes[0] == 2
    # callable selection: the three largest moduli
    thr = np.sort(ps.log_abs)[-3]
    pr = reorder_periodic_schur(ps, lambda la, ar: la >= thr)
    sel = pr.n_selected
    assert sel >= 3 and np.all(pr.log_abs[:sel] >= thr - 1e-12)
    assert_invariant(A, pr.subspace(sel))
    with pytest.raises(ConfigError):
        pr.subspace(1 if pr.block_sizes[0] == 2 else 8)
    with pytest.raises(ConfigError):
        reorder_periodic_schur(ps, "nonsense")
    with pytest.raises(ConfigError):
        reorder_periodic_schur(ps, np.ones(3, dtype=bool))


def test_stable_subspace_of_symplectic_product_is_lagrangian():
    """Factors expm(J S_k) are symplectic; the stable subspace of the product has dimension m
    and is Lagrangian (U^T J U = 0) at every position: what a periodic Riccati solver needs."""
    rng = np.random.default_rng(4)
    m, K = 3, 300
    n = 2 * m
    J = np.block([[np.zeros((m, m)), np.eye(m)], [-np.eye(m), np.zeros((m, m))]])
    S = rng.standard_normal((K, n, n)) * 0.3
    S = S + S.transpose(0, 2, 1) + 0.4 * np.eye(n)
    A = np.stack([sla.expm(J @ s) for s in S])
    ps = periodic_schur(A)
    assert np.allclose(np.sort(ps.log_abs), -np.sort(ps.log_abs)[::-1], atol=1e-9)
    assert np.min(np.abs(ps.log_abs)) > 1.0  # hyperbolic: no eigenvalue near the unit circle
    U, pr = invariant_subspace(ps, "stable")
    assert pr.n_selected == m
    assert_invariant(A, U, tol=1e-11)
    for k in range(K):
        assert np.abs(U[k].T @ J @ U[k]).max() < 1e-11


def test_swap_of_nearly_equal_eigenvalues_is_rejected_or_exact():
    """Blocks with (almost) the same eigenvalue: either SolverError or a correct subspace."""
    rng = np.random.default_rng(2)
    K, n = 10, 3
    R = np.triu(rng.standard_normal((K, n, n)))
    R[:, np.arange(n), np.arange(n)] = [1.0, 1.0 + 1e-15, 2.0]
    Z = np.stack([random_orthogonal(rng, n) for _ in range(K)])
    A = np.matmul(np.matmul(np.roll(Z, -1, axis=0), R), Z.transpose(0, 2, 1))
    ps = periodic_schur(A)
    order = np.argsort(ps.log_abs)
    mask = np.zeros(n, dtype=bool)
    mask[order[1]] = True  # one of the two (nearly) equal ones
    try:
        pr = reorder_periodic_schur(ps, mask)
    except SaddlectlError as exc:
        assert "rejected" in str(exc) or "singular" in str(exc)
    else:
        assert_schur_form(A, pr, tol=1e-12)
        assert_invariant(A, pr.subspace(1), tol=1e-10)


# --------------------------------------------------------------------------------------------
# input checking


@pytest.mark.parametrize(
    "bad",
    [np.zeros((3, 2, 3)), np.zeros((0, 2, 2)), np.zeros(4), np.full((2, 2, 2), np.nan), "x"],
)
def test_bad_factors_raise_config_error(bad):
    with pytest.raises(ConfigError):
        periodic_schur(bad)
    assert issubclass(ConfigError, ValueError)


def test_result_is_frozen():
    ps = periodic_schur(np.eye(2)[None] * 2.0)
    assert isinstance(ps, PeriodicSchur)
    import saddlectl.linalg
    import saddlectl.linalg.periodic_schur as module

    assert module.__name__ == "saddlectl.linalg.periodic_schur"  # not shadowed by the function
    assert saddlectl.linalg.PeriodicSchur is PeriodicSchur
    with pytest.raises(AttributeError):
        ps.T = None  # type: ignore[misc]
    assert np.allclose(ps.log_abs, np.log(2.0))
