"""Linear time-varying MPC of the feedback forces during a rotation protocol (cvxpy + Clarabel).

Plant
-----
About the on-axis equilibrium the lab-frame deviation obeys ds = J(theta(t)) s dt + B F dt + dW
(:class:`~saddlectl.linear.gaussian.LinearGaussianModel`; B = [0; I/m], E[dW dW'] = Q dt).
The controller samples at fs and holds the force over [t_k, t_k + h], h = 1/fs. The sampled plant
is :func:`saddlectl.linear.sampled.sampled_lab_plant`: exact where Omega is constant over
a sample; elsewhere theta turns by Omega h within a sample (up to ~0.3 rad at 10 MHz), so it
composes ``substeps`` exact Van Loan exponentials, each with J frozen at the substep's midpoint
angle (the exponential midpoint rule, second order in the substep):

    s_{k+1} = A_d[k] s_k + B_d[k] F_k + w_k,     Cov(w_k) = W_d[k].

Estimator
---------
The :class:`~saddlectl.control.kalman.KalmanFilter` in covariance form on y_k = C s_k + v_k,
C = [I 0], Cov(v_k) = V_d = diag(S_imp) fs (the simulator's white imprecision noise integrated
over a sample). Its covariance is deterministic, so it is shared by the whole ensemble; only the
estimates are per particle. At sample k (the simulator applies the returned force over
[t_k, t_k + h], no delay): measurement update with y_k, force from the filtered estimate,
prediction to k + 1 with that force.

MPC
---
Cost over the horizon of N samples starting at k (energy units, joules):

    sum_{j=0}^{N-1} (x_j' Q x_j + u_j' R u_j) + x_N' Q x_N,
    Q = diag(m w^2 a_r I, m a_v I),   R = a_u / (m w^2) I,

w the trap's largest rate (``lgm.series.rate_scale_rad_s``) and a_r, a_v, a_u the weights of
:class:`MpcSettings`; x_{j+1} = A_d[k+j] x_j + B_d[k+j] u_j, with B_d = 0 on samples outside the
protocol's feedback windows (no force acts there), |u_j| <= F_max per lab component and the soft
limit |x|, |y| <= r_max + sigma_j (sigma_j >= 0, penalty ``slack_weight`` times the L1 norm of
sigma in units of the length scale). Beyond the plant's last sample its last matrices are held.
The QP is posed in scaled units (positions in the initial position spread ell, velocities in
ell w, forces in m w^2 ell, cost in m w^2 ell^2) and built once with cvxpy parameters for the
initial state and the horizon's matrices (DPP: parameter-times-variable products only), so each
solve only re-applies the cached canonicalisation; ``rebuild=True`` constructs a fresh problem
with constants at every solve (the baseline of ``benchmarks/bench_mpc.py``). Only the first input
is applied (receding horizon).

Without active constraints the QP's first input is the linear law u_k = -K_k x_hat_{k|k} of the
finite-horizon backward Riccati recursion over samples k .. k + N - 1
(:func:`unconstrained_gains`); :func:`predict_closed_loop` propagates the joint covariance of the
state and the estimation error under that law, the filter and the feedback windows.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from saddlectl.control.closed_loop import closed_loop_maps
from saddlectl.control.kalman import KalmanFilter, kalman_recursion
from saddlectl.control.mpc.condensed import SOLVED as CONDENSED_SOLVED
from saddlectl.control.mpc.condensed import CondensedMpc, condensed_horizons
from saddlectl.errors import ConfigError, SolverError
from saddlectl.linalg.symmetric import symmetrize
from saddlectl.linear.sampled import SampledLabPlant, sampled_lab_plant

__all__ = [
    "MpcController",
    "MpcSettings",
    "predict_closed_loop",
    "unconstrained_gains",
]

#: statuses accepted from the QP solver
_SOLVED = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE, "certified", *CONDENSED_SOLVED)
#: the ways of solving the horizon QPs (:attr:`MpcSettings.qp`)
QP_PATHS = ("condensed", "cvxpy")
#: relative distance to the force limit at which an applied input counts as saturated
ACTIVE_RTOL = 1e-6
#: relative tolerance on the sample index t fs being an integer
SAMPLE_RTOL = 1e-6


# ------------------------------------------------------------------------------------------------
# settings and the linear law
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MpcSettings:
    """Tuning of :class:`MpcController`.

    Attributes
    ----------
    sample_rate_hz : float
        Controller rate fs [Hz].
    horizon : int
        Prediction horizon N [samples].
    position_weight, velocity_weight : float
        a_r, a_v: weights of m w^2 |r|^2 and m |v|^2 in the stage cost (dimensionless, >= 0).
    input_weight : float
        a_u: R = a_u / (m w^2) I [J/N^2] (dimensionless, > 0).
    force_limit_N : float, optional
        Bound on each lab component of the force [N]; None: the protocol's ``force_limit_N``
        (no bound if that is None too).
    position_limit_m : float, optional
        Soft bound on |x| and |y| (lab) [m]; None: no position constraint.
    slack_weight : float
        Penalty per unit of position-limit violation, in units of the length scale (> 0).
    solver : str
        cvxpy solver name (the ``"cvxpy"`` QP path).
    tolerance : float
        Clarabel's gap and feasibility tolerances (``tol_gap_abs``, ``tol_gap_rel``, ``tol_feas``)
        on either path (default 1e-8, Clarabel's own).
    qp : {"condensed", "cvxpy"}
        How the horizon QPs are solved: ``"condensed"`` (default) condensed onto the inputs for
        the whole ensemble at once, certified unconstrained optima and Clarabel for the rest
        (:mod:`saddlectl.control.mpc.condensed`); ``"cvxpy"`` one parametrised cvxpy problem
        solved per particle with ``solver``.
    """

    sample_rate_hz: float = 10e6
    horizon: int = 20
    position_weight: float = 1.0
    velocity_weight: float = 1.0
    input_weight: float = 1.0
    force_limit_N: float | None = None
    position_limit_m: float | None = None
    slack_weight: float = 1e3
    solver: str = "CLARABEL"
    tolerance: float = 1e-8
    qp: str = "condensed"

    def __post_init__(self):
        if not self.sample_rate_hz > 0 or not math.isfinite(self.sample_rate_hz):
            raise ConfigError(f"mpc.sample_rate_hz: got {self.sample_rate_hz!r}, expected a positive "
                              "rate")
        if int(self.horizon) != self.horizon or self.horizon < 1:
            raise ConfigError(f"mpc.horizon: got {self.horizon!r}, expected an integer >= 1")
        for name in ("position_weight", "velocity_weight"):
            value = getattr(self, name)
            if not value >= 0 or not math.isfinite(value):
                raise ConfigError(f"mpc.{name}: got {value!r}, expected a finite weight >= 0")
        for name in ("input_weight", "slack_weight"):
            value = getattr(self, name)
            if not value > 0 or not math.isfinite(value):
                raise ConfigError(f"mpc.{name}: got {value!r}, expected a positive weight")
        if not 0 < self.tolerance < 1:
            raise ConfigError(f"mpc.tolerance: got {self.tolerance!r}, expected a number in (0, 1)")
        if self.qp not in QP_PATHS:
            raise ConfigError(f"mpc.qp: got {self.qp!r}, expected one of {', '.join(QP_PATHS)}")
        for name in ("force_limit_N", "position_limit_m"):
            value = getattr(self, name)
            if value is not None and not (value > 0 and math.isfinite(value)):
                raise ConfigError(f"mpc.{name}: got {value!r}, expected a finite positive limit "
                                  "or None")

    def effective_force_limit(self, protocol) -> float | None:
        """The force bound [N] in use: ``force_limit_N``, else the protocol's, else None."""
        limit = self.force_limit_N if self.force_limit_N is not None else protocol.force_limit_N
        if limit is not None and not limit > 0:
            raise ConfigError(f"protocol.force_limit_N: got {limit!r}, expected a positive limit")
        return limit


def _horizon_indices(n_plant: int, horizon: int) -> np.ndarray:
    """(n_plant, N) plant sample of horizon stage j from start k: min(k + j, n - 1)."""
    return np.minimum(np.arange(n_plant)[:, None] + np.arange(horizon)[None, :], n_plant - 1)


def _rate_scale(lgm) -> float:
    return float(lgm.series.rate_scale_rad_s)


def _scaled_matrices(lgm, protocol, plant: SampledLabPlant, length_m: float):
    """A_d, B_d in scaled units (positions / ell, velocities / (ell w), forces / (m w^2 ell)), B_d
    set to zero on the samples outside the feedback windows; and the state scale (6,) and force
    scale [N]."""
    w = _rate_scale(lgm)
    d = length_m * np.array([1.0, 1.0, 1.0, w, w, w])
    u0 = lgm.mass_kg * w**2 * length_m
    on = protocol.feedback_on(plant.times_s)
    a_s = plant.A_d * (1.0 / d)[None, :, None] * d[None, None, :]
    b_s = plant.B_d * (1.0 / d)[None, :, None] * u0 * on[:, None, None]
    return a_s, b_s, d, u0


def _stage_weights(settings: MpcSettings) -> tuple[np.ndarray, float]:
    """Diagonal of the scaled state weight (6,) and the scaled input weight."""
    q = np.array([settings.position_weight] * 3 + [settings.velocity_weight] * 3)
    return q, settings.input_weight


def unconstrained_gains(lgm, protocol, plant: SampledLabPlant, settings: MpcSettings) -> np.ndarray:
    """Receding-horizon gains K_k [N/m, N s/m] of the MPC without active constraints.

    For each start sample k, the backward Riccati recursion of the MPC cost over samples
    k .. k + N - 1 (terminal weight Q, the plant's last matrices held beyond its end, B_d = 0
    outside the feedback windows) gives the first-stage gain: u_k = -K_k x_hat_{k|k}.

    Parameters
    ----------
    lgm : LinearGaussianModel
    protocol : Protocol
        Supplies the feedback windows.
    plant : SampledLabPlant
        From :func:`~saddlectl.linear.sampled.sampled_lab_plant`.
    settings : MpcSettings

    Returns
    -------
    ndarray (n, 3, 6)
        K_k for k = 0 .. n - 1 (zero on samples outside the feedback windows).
    """
    a_s, b_s, d, u0 = _scaled_matrices(lgm, protocol, plant, 1.0)
    q, r = _stage_weights(settings)
    idx = _horizon_indices(plant.n_samples, settings.horizon)
    p = np.broadcast_to(np.diag(q), (plant.n_samples, 6, 6)).copy()
    gain = np.zeros((plant.n_samples, 3, 6))
    for j in range(settings.horizon - 1, -1, -1):
        a, b = a_s[idx[:, j]], b_s[idx[:, j]]
        bt_p = np.swapaxes(b, 1, 2) @ p
        gain = np.linalg.solve(r * np.eye(3) + bt_p @ b, bt_p @ a)
        p = symmetrize(np.diag(q) + np.swapaxes(a, 1, 2) @ p @ (a - b @ gain))
    return gain * u0 / d[None, None, :]


def _measurement_covariance(plant: SampledLabPlant) -> np.ndarray:
    if plant.V_d is None:
        raise ConfigError("detection: the setup has no detection section (efficiency x, y, z); give "
                          "measurement_psd")
    return plant.V_d


def _check_covariance(covariance0) -> np.ndarray:
    cov = np.asarray(covariance0, float)
    if cov.shape != (6, 6) or not np.all(np.isfinite(cov)) or np.any(np.diag(cov)[:3] <= 0):
        raise ConfigError("covariance0: expected a finite 6 x 6 covariance with positive position "
                          "variances")
    return symmetrize(cov)


def _plant_samples(protocol, settings: MpcSettings) -> int:
    """Samples covering the protocol plus one horizon of look-ahead."""
    return math.ceil(protocol.duration_s * settings.sample_rate_hz - SAMPLE_RTOL) + settings.horizon


# ------------------------------------------------------------------------------------------------
# closed-loop prediction
# ------------------------------------------------------------------------------------------------


def predict_closed_loop(lgm, protocol, settings: MpcSettings, covariance0: np.ndarray,
                        n_samples: int, *, measurement_psd=None, substeps: int = 8) -> np.ndarray:
    """Lab-frame state covariance at the samples under the unconstrained MPC law and the filter.

    The state x and the prior estimation error e = x - x_hat_{k|k-1} evolve as

        x_{k+1} = (A_d - B_d K) x + B_d K (I - M C) e - B_d K M v + w,
        e_{k+1} = A_d (I - M C) e - A_d M v + w,

    (:func:`~saddlectl.control.closed_loop.closed_loop_maps`, delay 0) with K = K_k of
    :func:`unconstrained_gains` inside the feedback windows and 0 outside, M the Kalman gain
    (:func:`~saddlectl.control.kalman.kalman_recursion`, Joseph form), v ~ N(0, diag(S_imp) fs),
    w ~ N(0, W_d); x_0 ~ N(0, covariance0), x_hat_{0|-1} = 0.

    Parameters
    ----------
    lgm : LinearGaussianModel
    protocol : Protocol
    settings : MpcSettings
    covariance0 : ndarray (6, 6)
        Covariance of the lab state at t = 0 [m^2, m^2/s, m^2/s^2] (and the filter's prior).
    n_samples : int
        Number of samples to propagate.
    measurement_psd : array_like (3,), optional
        Two-sided imprecision PSD per lab axis [m^2 s] (default: the model's detection).
    substeps : int
        Pieces per sample of :func:`~saddlectl.linear.sampled.sampled_lab_plant`.

    Returns
    -------
    ndarray (n_samples + 1, 6, 6)
        Cov(x_k) at t_k = k / fs, k = 0 .. n_samples [m^2, m^2/s, m^2/s^2].
    """
    cov0 = _check_covariance(covariance0)
    plant = sampled_lab_plant(lgm, protocol.drive, settings.sample_rate_hz, n_samples + settings.horizon,
                              substeps=substeps, measurement_psd=measurement_psd)
    gains = unconstrained_gains(lgm, protocol, plant, settings)
    head = plant.window(0, n_samples)
    filt = kalman_recursion(head.A_d, head.C_d, head.W_d, _measurement_covariance(plant), cov0)
    maps = closed_loop_maps(head, gains[:n_samples], filt.gains, delay_samples=0)
    joint = np.block([[cov0, cov0], [cov0, cov0]])
    out = np.empty((n_samples + 1, 6, 6))
    out[0] = cov0
    for k in range(n_samples):
        f = maps.transition[k]
        joint = symmetrize(f @ joint @ f.T + maps.noise_covariance[k])
        out[k + 1] = joint[:6, :6]
    return out


# ------------------------------------------------------------------------------------------------
# the controller
# ------------------------------------------------------------------------------------------------


class MpcController:
    """LTV MPC with a Kalman filter for an ensemble, in the simulator's controller protocol.

    Run it with ``simulate(..., omega=protocol.schedule, controller=ctrl,
    sample_rate_hz=settings.sample_rate_hz)`` (no delay, an integrator step with 1/(fs dt_s) an
    integer).

    Parameters
    ----------
    lgm : LinearGaussianModel
    protocol : Protocol
        Omega(t) and the feedback windows; outside them the force is zero and no QP is solved.
    settings : MpcSettings
    n_particles : int
        Ensemble size.
    covariance0 : ndarray (6, 6)
        Prior covariance of the lab state at t = 0 [m^2, m^2/s, m^2/s^2] (prior mean zero); its
        position variances also set the QP's length scale.
    rebuild : bool
        Construct a new cvxpy problem with constant data at every solve (benchmark baseline)
        instead of updating the parameters of one problem built here.
    measurement_psd : array_like (3,), optional
        Two-sided imprecision PSD per lab axis [m^2 s] the filter assumes (default: the model's
        detection, as the simulator draws it).

    Attributes
    ----------
    plant : SampledLabPlant
        The sampled plant over the protocol plus one horizon.
    estimator : KalmanFilter
        The filter (covariance form) of the ensemble.
    gains : ndarray (n, 3, 6)
        :func:`unconstrained_gains` of the plant [N/m, N s/m].
    solve_times_s : list of float
        Wall-clock time of each QP [s] (construction or parameter update plus solve).
    statuses : collections.Counter
        Solver statuses.
    x_hat : ndarray (n_particles, 6)
        Current estimates (prior for the next sample) [m, m/s].
    filter_covariance : ndarray (6, 6)
        The filter's current covariance [m^2, m^2/s, m^2/s^2].
    """

    def __init__(self, lgm, protocol, settings: MpcSettings, n_particles: int, covariance0, *,
                 rebuild: bool = False, measurement_psd=None):
        if n_particles < 1:
            raise ConfigError(f"n_particles: got {n_particles!r}, expected >= 1")
        if settings.solver not in cp.installed_solvers():
            raise ConfigError(f"mpc.solver: got {settings.solver!r}, expected one of "
                              f"{', '.join(cp.installed_solvers())}")
        self.lgm, self.protocol, self.settings = lgm, protocol, settings
        self.n_particles = int(n_particles)
        self.rebuild = bool(rebuild)
        self.covariance0 = _check_covariance(covariance0)
        self.force_limit_N = settings.effective_force_limit(protocol)
        self.fs = settings.sample_rate_hz
        self.equilibrium = np.asarray(lgm.equilibrium[:3], float)
        self.plant = sampled_lab_plant(lgm, protocol.drive, self.fs, _plant_samples(protocol, settings),
                                       measurement_psd=measurement_psd)
        self.meas_cov = _measurement_covariance(self.plant)
        self.estimator = KalmanFilter(self.plant.C_d, self.n_particles,
                                      initial_covariance=self.covariance0,
                                      measurement_covariance=self.meas_cov)
        self.gains = unconstrained_gains(lgm, protocol, self.plant, settings)
        self.length_m = math.sqrt(float(np.mean(np.diag(self.covariance0)[:3])))
        self._a_s, self._b_s, self._d, self._u0 = _scaled_matrices(lgm, protocol, self.plant,
                                                                   self.length_m)
        self._idx = _horizon_indices(self.plant.n_samples, settings.horizon)
        self._condensed = None
        if settings.qp == "condensed" and not self.rebuild:
            q, r = _stage_weights(settings)
            self._condensed = CondensedMpc(
                self._stage_matrices, q, r, settings.horizon,
                force_bound=None if self.force_limit_N is None else self.force_limit_N / self._u0,
                position_bound=(None if settings.position_limit_m is None
                                else settings.position_limit_m / self.length_m),
                slack_weight=settings.slack_weight, tolerance=settings.tolerance)
        elif not self.rebuild:
            n = settings.horizon
            self._x0 = cp.Parameter(6, name="x0")
            self._a_par = [cp.Parameter((6, 6), name=f"A{j}") for j in range(n)]
            self._b_par = [cp.Parameter((6, 3), name=f"B{j}") for j in range(n)]
            self._problem, self._u = self._build(self._x0, self._a_par, self._b_par)
            if not self._problem.is_dpp():
                raise SolverError("the MPC problem is not DPP: cvxpy would recompile it per solve")
        self.reset()

    # -------------------------------------------------------------- problem
    def _build(self, x0, a_list, b_list) -> tuple[cp.Problem, cp.Variable]:
        """The horizon QP for x0 and the stage matrices (parameters or arrays), scaled units."""
        n = self.settings.horizon
        x = cp.Variable((6, n + 1))
        u = cp.Variable((3, n))
        cons = [x[:, 0] == x0]
        cons += [x[:, j + 1] == a_list[j] @ x[:, j] + b_list[j] @ u[:, j] for j in range(n)]
        q, r = _stage_weights(self.settings)
        cost = (q[0] * cp.sum_squares(x[:3, 1:]) + q[3] * cp.sum_squares(x[3:, 1:])
                + r * cp.sum_squares(u))
        if self.force_limit_N is not None:
            bound = self.force_limit_N / self._u0
            cons += [u <= bound, u >= -bound]
        if self.settings.position_limit_m is not None:
            slack = cp.Variable((2, n), nonneg=True)
            bound = self.settings.position_limit_m / self.length_m
            cons += [x[:2, 1:] <= bound + slack, x[:2, 1:] >= -bound - slack]
            cost = cost + self.settings.slack_weight * cp.sum(slack)
        return cp.Problem(cp.Minimize(cost), cons), u

    def _solver_options(self) -> dict:
        if self.settings.solver != "CLARABEL":
            return {}
        tol = self.settings.tolerance
        return {"tol_gap_abs": tol, "tol_gap_rel": tol, "tol_feas": tol}

    def _stage_matrices(self, ks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        idx = self._idx[np.minimum(ks, self.plant.n_samples - 1)]
        return self._a_s[idx], self._b_s[idx]

    def _set_horizon(self, k: int) -> None:
        idx = self._idx[min(k, self.plant.n_samples - 1)]
        for j, i in enumerate(idx):
            self._a_par[j].value = self._a_s[i]
            self._b_par[j].value = self._b_s[i]
        self._horizon_k = k

    def solve(self, k: int, x0: np.ndarray) -> np.ndarray:
        """First input u_0 [N] (3,) of the horizon QP from sample k and lab state x0 [m, m/s].

        If the solver does not return an optimal (or optimal-inaccurate) solution — in practice
        when a particle has run away beyond what the force limit can hold and the scaled QP data
        reach ~1e8 — the unconstrained law -K_k x0 clipped to the force limit is applied instead
        and counted as ``"fallback"`` in :attr:`statuses`.
        """
        return self.solve_batch(k, np.asarray(x0, float)[None, :])[0]

    def solve_batch(self, k: int, x0: np.ndarray) -> np.ndarray:
        """First inputs [N] (n, 3) of the horizon QPs from sample k for lab states x0 (n, 6).

        The condensed path (:attr:`MpcSettings.qp`) solves them together; the cvxpy path one by one
        (:meth:`solve`'s fallback and clipping apply to each).
        """
        x0 = np.atleast_2d(np.asarray(x0, float))
        if self._condensed is None:
            return np.array([self._solve_cvxpy(k, x) for x in x0]).reshape(-1, 3)
        u, statuses, times = self._condensed.solve(k, x0 / self._d)
        self.solve_times_s.extend(times.tolist())
        forces = np.empty((len(x0), 3))
        for p, status in enumerate(statuses):
            self.statuses[status] += 1
            forces[p] = self._accept(k, x0[p], u[p] if status in _SOLVED else None)
        return forces

    def _accept(self, k: int, x0: np.ndarray, u_scaled) -> np.ndarray:
        """The force [N] from a solved first input (scaled), else the clipped linear fallback."""
        if u_scaled is not None:
            force = u_scaled * self._u0
        else:
            self.statuses["fallback"] += 1
            force = -self.gains[min(k, self.plant.n_samples - 1)] @ x0
        if self.force_limit_N is not None:  # interior-point solutions sit within tolerance of it
            force = np.clip(force, -self.force_limit_N, self.force_limit_N)
        return force

    def _solve_cvxpy(self, k: int, x0: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        x0_s = np.asarray(x0, float) / self._d
        if self.rebuild:
            idx = self._idx[min(k, self.plant.n_samples - 1)]
            problem, u = self._build(x0_s, list(self._a_s[idx]), list(self._b_s[idx]))
            problem.solve(solver=self.settings.solver, **self._solver_options())
        else:
            if self._horizon_k != k:
                self._set_horizon(k)
            self._x0.value = x0_s
            problem, u = self._problem, self._u
            problem.solve(solver=self.settings.solver, warm_start=True, **self._solver_options())
        self.solve_times_s.append(time.perf_counter() - t0)
        self.statuses[problem.status] += 1
        solved = problem.status in _SOLVED and u.value is not None
        return self._accept(k, x0, u.value[:, 0] if solved else None)

    def condensed_problems(self) -> dict:
        """The condensed horizon QPs of every plant sample and their scales (for ``export-mpc``).

        Returns
        -------
        dict
            ``feedback`` (n,) bool, ``H``, ``F``, ``K``, ``S``, ``S_x`` (n, ...) of
            :func:`~saddlectl.control.mpc.condensed.condensed_horizons` (scaled units),
            ``state_scale`` (6,) [m, m/s], ``force_scale_N``, ``force_bound`` and
            ``position_bound`` (scaled, or None), ``slack_weight``, ``sample_rate_hz``.
        """
        q, r = _stage_weights(self.settings)
        ks = np.arange(self.plant.n_samples)
        hz = condensed_horizons(*self._stage_matrices(ks), q, r)
        return {"feedback": self.protocol.feedback_on(self.plant.times_s).astype(bool),
                "H": hz.H, "F": hz.F, "K": hz.K, "S": hz.S, "S_x": hz.S_x,
                "state_scale": self._d.copy(), "force_scale_N": float(self._u0),
                "force_bound": None if self.force_limit_N is None else self.force_limit_N / self._u0,
                "position_bound": (None if self.settings.position_limit_m is None
                                   else self.settings.position_limit_m / self.length_m),
                "slack_weight": float(self.settings.slack_weight), "sample_rate_hz": float(self.fs)}

    # -------------------------------------------------------------- controller protocol
    def reset(self) -> None:
        """Restart at sample 0: zero estimates, prior covariance ``covariance0``, empty records."""
        self.estimator.reset()
        self.solve_times_s: list[float] = []
        self.statuses: Counter = Counter()
        self._n_applied = 0
        self._n_active = 0
        self._last_k = -1
        self._horizon_k = -1

    @property
    def x_hat(self) -> np.ndarray:
        """Current estimates (n_particles, 6) [m, m/s]."""
        return self.estimator.x_hat

    @property
    def filter_covariance(self) -> np.ndarray:
        """The filter's current covariance (6, 6) [m^2, m^2/s, m^2/s^2]."""
        return self.estimator.covariance

    @property
    def active_force_fraction(self) -> float:
        """Fraction of the applied (solved) inputs with a component at the force limit."""
        return self._n_active / self._n_applied if self._n_applied else 0.0

    def step(self, t: float, y: np.ndarray) -> np.ndarray:
        """Lab forces [N] (n_particles, 3) for the measured lab positions y [m] at time t [s]."""
        kf = t * self.fs
        k = round(kf)
        if abs(kf - k) > SAMPLE_RTOL or k != self._last_k + 1:
            raise ConfigError(f"controller called at t = {t:.9g} s (sample {kf:.6f}) after sample "
                              f"{self._last_k}: the simulator's sample period must be 1/fs = "
                              f"{1 / self.fs:.9g} s (choose dt_s with 1/(fs dt_s) an integer)")
        self._last_k = k
        i = min(k, self.plant.n_samples - 1)
        y = np.asarray(y, float)
        alive = np.all(np.isfinite(y), axis=1)
        x_f = self.estimator.update(y - self.equilibrium, valid=alive)
        force = np.zeros((self.n_particles, 3))
        if self.protocol.feedback_on(k / self.fs) and alive.any():
            force[alive] = self.solve_batch(k, x_f[alive])
            if self.force_limit_N is not None:
                at_limit = np.any(np.abs(force[alive]) >= (1 - ACTIVE_RTOL) * self.force_limit_N,
                                  axis=1)
                self._n_active += int(np.sum(at_limit))
            self._n_applied += int(np.sum(alive))
        self.estimator.predict(self.plant.A_d[i], input_matrix=self.plant.B_d[i], u=force,
                               noise_covariance=self.plant.W_d[i])
        return force
