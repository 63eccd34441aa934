"""The MPC's horizon QP condensed onto the inputs, solved for a whole ensemble at once.

The horizon QP of :class:`~saddlectl.control.mpc.MpcController` (scaled units; cost
sum_j x_j' Q x_j + r |u_j|^2 + rho 1' sigma, x_{j+1} = A_j x_j + B_j u_j, |u| <= u_max, |x|, |y| <=
p_max + sigma, sigma >= 0) depends on the particle only through its initial state x0. Eliminating
the states (x_j = Phi_j x0 + Gamma_j u, u the stacked inputs) leaves, per start sample k,
(built for :data:`CHUNK` consecutive start samples at once, batched)

    min_u,sigma  1/2 u' H u + x0' F' u + rho 1' sigma
    s.t.  |u| <= u_max,  |S u + S_x x0| <= p_max + sigma,  sigma >= 0,

H = 2 (sum_j Gamma_j' Q Gamma_j + r I), F = 2 sum_j Gamma_j' Q Phi_j, S, S_x the x and y rows of
Gamma, Phi. H, F, S, S_x are shared by every particle at sample k; they are built once per sample.

Solution, for all particles at once: the unconstrained minimiser u* = K x0, K = -H^-1 F (one matrix
product for the ensemble). Where u* satisfies every constraint, (u*, sigma = 0) is the QP's unique
optimum (it is feasible and minimises a lower bound of the objective): a certificate, no
iteration. The other particles' QPs go to Clarabel directly, in the uncondensed (sparse, banded)
form that its sparse factorisation handles well (the condensed form's dense KKT system is ~30x
slower there); its matrices are updated in place once per sample that needs them, so the KKT
structure is reused. Statuses: ``"certified"`` (unconstrained optimum feasible) or Clarabel's.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import clarabel
import numpy as np
from scipy import sparse

from saddlectl.errors import SolverError

#: horizons condensed together (batched over start samples)
CHUNK = 64
#: statuses of Clarabel accepted as solved
SOLVED = ("Solved", "AlmostSolved")


@dataclass(frozen=True)
class CondensedHorizon:
    """The condensed QP of one start sample (scaled units).

    Attributes
    ----------
    H : ndarray (3N, 3N)
        Hessian of the input cost.
    F : ndarray (3N, 6)
        Linear term: q = F x0.
    K : ndarray (3N, 6)
        Unconstrained minimiser u* = K x0 = -H^-1 F x0.
    S, S_x : ndarray (2N, 3N), (2N, 6)
        Transverse positions x, y of stages 1..N: S u + S_x x0.
    """

    H: np.ndarray
    F: np.ndarray
    K: np.ndarray
    S: np.ndarray
    S_x: np.ndarray


def condensed_horizons(a_s, b_s, q_diag, r: float) -> CondensedHorizon:
    """Condensed QPs of m horizons at once: stage matrices a_s (m, N, 6, 6), b_s (m, N, 6, 3).

    Returns a :class:`CondensedHorizon` whose arrays carry a leading axis m.
    """
    m, n = a_s.shape[:2]
    phi = np.broadcast_to(np.eye(6), (m, 6, 6)).copy()
    gamma = np.zeros((m, 6, 3 * n))
    h = np.broadcast_to(r * np.eye(3 * n), (m, 3 * n, 3 * n)).copy()
    f = np.zeros((m, 3 * n, 6))
    s, s_x = np.zeros((m, 2 * n, 3 * n)), np.zeros((m, 2 * n, 6))
    for j in range(n):
        gamma = a_s[:, j] @ gamma
        gamma[:, :, 3 * j:3 * j + 3] += b_s[:, j]
        phi = a_s[:, j] @ phi
        weighted = np.swapaxes(gamma, 1, 2) * q_diag[None, None, :]
        h += weighted @ gamma
        f += weighted @ phi
        s[:, 2 * j:2 * j + 2], s_x[:, 2 * j:2 * j + 2] = gamma[:, :2], phi[:, :2]
    h = h + np.swapaxes(h, 1, 2)  # 2 x the symmetrised sum
    f = 2 * f
    return CondensedHorizon(H=h, F=f, K=-np.linalg.solve(h, f), S=s, S_x=s_x)


class CondensedMpc:
    """Batch solver of the MPC's horizon QPs (module docstring), in scaled units.

    Parameters
    ----------
    stage_matrices : callable
        ``stage_matrices(ks) -> (a_s, b_s)``: the scaled A_j, B_j (m, N, 6, 6), (m, N, 6, 3) of the
        horizons from the samples ``ks`` (m,).
    q_diag : ndarray (6,)
        Diagonal of the scaled state weight.
    r : float
        Scaled input weight.
    horizon : int
        N.
    force_bound, position_bound : float or None
        u_max and p_max in scaled units (None: no such constraint).
    slack_weight : float
        rho.
    tolerance : float
        Clarabel's gap and feasibility tolerances for the particles that need it.
    """

    def __init__(self, stage_matrices, q_diag, r: float, horizon: int, *, force_bound, position_bound,
                 slack_weight: float, tolerance: float = 1e-8):
        self._stages = stage_matrices
        self.q_diag, self.r, self.n = np.asarray(q_diag, float), float(r), int(horizon)
        self.force_bound, self.position_bound = force_bound, position_bound
        self.slack_weight = float(slack_weight)
        self.tolerance = float(tolerance)
        self._k = None
        self._chunk_start = None
        self._solver = None
        self._solver_k = None

    def horizon(self, k: int) -> CondensedHorizon:
        """The condensed QP from sample k (built with the next :data:`CHUNK` - 1 samples' at once)."""
        if self._k != k:
            if self._chunk_start is None or not 0 <= k - self._chunk_start < CHUNK:
                self._chunk = condensed_horizons(*self._stages(np.arange(k, k + CHUNK)), self.q_diag,
                                                 self.r)
                self._chunk_start = k
            i = k - self._chunk_start
            c = self._chunk
            self._horizon = CondensedHorizon(H=c.H[i], F=c.F[i], K=c.K[i], S=c.S[i], S_x=c.S_x[i])
            self._k = k
            self._solver_k = None  # Clarabel gets this sample's matrices when a particle needs it
        return self._horizon

    def solve(self, k: int, x0) -> tuple[np.ndarray, list[str], np.ndarray]:
        """First inputs (n, 3), statuses and wall times [s] of the QPs from sample k for states x0 (n, 6).

        A particle's time is its share of the batch (the horizon's construction, if new, and the
        certificate) plus its own Clarabel solve, if it needs one.
        """
        t0 = time.perf_counter()
        hz = self.horizon(k)
        x0 = np.atleast_2d(np.asarray(x0, float))
        u = x0 @ hz.K.T
        ok = np.ones(len(x0), dtype=bool)
        if self.force_bound is not None:
            ok &= np.all(np.abs(u) <= self.force_bound, axis=1)
        if self.position_bound is not None:
            ok &= np.all(np.abs(u @ hz.S.T + x0 @ hz.S_x.T) <= self.position_bound, axis=1)
        statuses = ["certified"] * len(x0)
        times = np.full(len(x0), (time.perf_counter() - t0) / len(x0))
        for p in np.flatnonzero(~ok):
            t1 = time.perf_counter()
            u[p], statuses[p] = self._clarabel(hz, x0[p])
            times[p] += time.perf_counter() - t1
        return u[:, :3], statuses, times

    # ---------------------------------------------------------------- Clarabel
    def _qp_matrices(self, k: int):
        """(P diagonal, q, A, its pattern, b0, b1, n_eq) of the uncondensed QP from sample k.

        Over z = (x_0..x_N, u, sigma): the equalities x_0 = x0 and x_{j+1} - A_j x_j - B_j u_j = 0
        (the zero cone), then the inequalities, A z + s = b, s >= 0, b = b0 + b1 x0. The pattern
        holds the whole A_j, B_j blocks, so that every sample's matrix has the same structure (the
        solver is updated in place).
        """
        a_s, b_s = (m[0] for m in self._stages(np.array([k])))
        a, b0, b1, n_eq = self._uncondensed_rows(a_s, b_s)
        pattern = self._uncondensed_rows(np.ones_like(a_s), np.ones_like(b_s))[0] != 0
        nx, nu = 6 * (self.n + 1), 3 * self.n
        p = np.zeros(a.shape[1])
        p[6:nx] = np.tile(2 * self.q_diag, self.n)
        p[nx:nx + nu] = 2 * self.r
        q = np.zeros(a.shape[1])
        q[nx + nu:] = self.slack_weight
        return p, q, a, pattern, b0, b1, n_eq

    def _uncondensed_rows(self, a_s, b_s):
        n = self.n
        nx, nu = 6 * (n + 1), 3 * n
        ns = 2 * n if self.position_bound is not None else 0
        nz = nx + nu + ns
        rows = [np.hstack([np.eye(6), np.zeros((6, nz - 6))])]
        for j in range(n):
            row = np.zeros((6, nz))
            row[:, 6 * (j + 1):6 * (j + 2)] = np.eye(6)
            row[:, 6 * j:6 * (j + 1)] = -a_s[j]
            row[:, nx + 3 * j:nx + 3 * j + 3] = -b_s[j]
            rows.append(row)
        b0, b1 = [np.zeros(nx)], [np.vstack([np.eye(6), np.zeros((nx - 6, 6))])]
        if self.force_bound is not None:
            eye = np.zeros((nu, nz))
            eye[:, nx:nx + nu] = np.eye(nu)
            rows += [eye, -eye]
            b0 += [np.full(2 * nu, self.force_bound)]
            b1 += [np.zeros((2 * nu, 6))]
        if ns:
            pick = np.zeros((ns, nz))
            for j in range(n):
                pick[2 * j:2 * j + 2, 6 * (j + 1):6 * (j + 1) + 2] = np.eye(2)
            slack = np.zeros((ns, nz))
            slack[:, nx + nu:] = -np.eye(ns)
            rows += [pick + slack, -pick + slack, slack]
            b0 += [np.full(2 * ns, self.position_bound), np.zeros(ns)]
            b1 += [np.zeros((3 * ns, 6))]
        return np.vstack(rows), np.concatenate(b0), np.vstack(b1), nx

    def _refresh_solver(self) -> None:
        """Put this sample's matrices into the Clarabel solver (built on first use, then updated)."""
        p, q, a, pattern, self._b0, self._b1, n_eq = self._qp_matrices(self._k)
        matrix = _dense_pattern(pattern, a)
        if self._solver is None:
            settings = clarabel.DefaultSettings()
            settings.verbose = False
            settings.presolve_enable = False
            settings.input_sparse_dropzeros = False
            settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = self.tolerance
            cones = [clarabel.ZeroConeT(n_eq), clarabel.NonnegativeConeT(len(self._b0) - n_eq)]
            self._solver = clarabel.DefaultSolver(_dense_pattern(np.diag(p) != 0, np.diag(p)), q,
                                                  matrix, self._b0, cones, settings)
        else:
            self._solver.update(A=matrix.data)

    def _clarabel(self, hz: CondensedHorizon, x0: np.ndarray) -> tuple[np.ndarray, str]:
        if self.force_bound is None and self.position_bound is None:
            raise SolverError("condensed MPC: no constraint, yet the unconstrained optimum failed")
        if self._solver_k != self._k:
            self._refresh_solver()
            self._solver_k = self._k
        self._solver.update(b=self._b0 + self._b1 @ x0)
        solution = self._solver.solve()
        status = str(solution.status)
        nx = 6 * (self.n + 1)
        if status not in SOLVED:
            return np.full(3 * self.n, np.nan), status
        return np.asarray(solution.x[nx:nx + 3 * self.n]), status


def _dense_pattern(pattern: np.ndarray, values: np.ndarray) -> sparse.csc_matrix:
    """CSC matrix with the nonzero pattern of ``pattern`` (explicit zeros kept) and ``values``."""
    cols, rows = np.nonzero(pattern.T)  # column-major order
    matrix = sparse.csc_matrix((values[rows, cols], (rows, cols)), shape=values.shape)
    if matrix.nnz != rows.size:
        raise SolverError("condensed MPC: the sparse pattern lost entries")
    return matrix
