"""Optimal stopping protocols: smooth ramps (direct single shooting) and optimal switching times.

Both optimisers minimise the same :class:`~saddlectl.protocols.gaussian.ExpansionObjective` of
the lab-frame state at T (the spread or the coherence length along the direction), subject to the
escape-probability bound, the purity floor, 0 <= Omega <= Omega_max, |dOmega/dt| <= slew and
Omega(T) = 0, with CasADi Opti and IPOPT; a light-off time (the release: free flight to T, gas
only) is optimised by :func:`optimal_switching` with ``release=True`` and kept by
:func:`optimal_ramp` from its warm start:

* :func:`optimal_ramp` — dOmega/dt piecewise constant on N intervals (Omega piecewise linear, theta
  its exact integral); the covariance is chained through the intervals (single shooting, in units
  of the initial standard deviations), the node values of Omega are the variables, IPOPT
  (quasi-Newton or exact Hessians of the expanded SX problem) solves to :data:`RAMP_TOLERANCE`;
* :func:`optimal_switching` — dwell at given Omega levels, switch between them at the slew limit;
  the dwell times (hence the switching times) are optimised, the covariance is integrated through
  the phases by time scaling (single shooting), from the best point of a grid search.

The covariance dynamics use the same lab-frame Jacobian series as
:meth:`LinearGaussianModel.propagate`, integrated by RK4 at the exact theta(t) of each sub-step
(:class:`CovarianceIntegrator`, with the determinant and purity states for a quantum objective);
every result is re-evaluated with the adaptive propagator and reported with that value. Dwell
times are IPOPT variables in units of the free time and every single-variable bound is an IPOPT
bound (``detect_simple_bounds``): IPOPT's iterates then never integrate a negative dwell through the
inverted potential.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from saddlectl.errors import ConfigError
from saddlectl.linear.gaussian import LinearGaussianModel, free_jacobian
from saddlectl.protocols.coherence import CoherencePropagation
from saddlectl.protocols.gaussian import (
    ExpansionMetrics,
    ExpansionObjective,
    objective_value,
    peak_separation_m,
    predicted_metrics,
    transverse_escape_probability,
)
from saddlectl.protocols.protocol import Protocol

#: largest |rate| x RK4 sub-step (the Jacobian turns at 2 Omega); fourth order: at 0.1 the optimisers'
#: J is off by ~3e-3 from the adaptive propagator (measured; 2e-4 at 0.05), which reports every result
MAX_PHASE_STEP = 0.1
#: IPOPT's tolerance for :func:`optimal_ramp`: the covariance grows by up to 1e7 in variance through
#: ~1000 RK4 steps, and the rounding of the gradient then floors the scaled dual infeasibility at
#: ~2e-7 (measured: the line search stalls there at tol 1e-8); 1e-6 is met reliably above it.
RAMP_TOLERANCE = 1e-6
#: L-BFGS pairs kept by IPOPT in :func:`optimal_ramp` (more than its ~30 variables: a full-rank
#: quasi-Newton Hessian; with the default 6 pairs an earlier formulation did not converge in 500
#: iterations)
LBFGS_HISTORY = 40


@dataclass(frozen=True)
class ProblemSetup:
    """The fixed data of a stopping problem.

    Attributes
    ----------
    omega0_rad_s : float
        Omega at t = 0 [rad/s] (the rotating trap the particle was prepared in).
    duration_s : float
        T [s]; Omega(T) = 0.
    omega_max_rad_s, slew_limit_rad_s2 : float
        Bounds on Omega [rad/s] and |dOmega/dt| [rad/s^2].
    covariance0 : ndarray (6, 6)
        Lab-frame covariance at t = 0.
    objective : ExpansionObjective
    theta0_rad : float
        Saddle angle at t = 0 [rad].
    """

    omega0_rad_s: float
    duration_s: float
    omega_max_rad_s: float
    slew_limit_rad_s2: float
    covariance0: np.ndarray
    objective: ExpansionObjective
    theta0_rad: float = 0.0

    def __post_init__(self):
        if not 0 <= self.omega0_rad_s <= self.omega_max_rad_s:
            raise ConfigError(f"omega0: got {self.omega0_rad_s:.6g} rad/s, expected within "
                              f"[0, omega_max = {self.omega_max_rad_s:.6g}]")
        if self.duration_s <= self.omega0_rad_s / self.slew_limit_rad_s2:
            raise ConfigError(f"duration_s: got {self.duration_s:.6g} s, expected more than the "
                              f"fastest stop omega0/slew = "
                              f"{self.omega0_rad_s / self.slew_limit_rad_s2:.6g} s")

    def protocol_kwargs(self, label: str) -> dict:
        """Keyword arguments of :class:`~saddlectl.protocols.protocol.Protocol`: this problem's bounds
        and start angle, and ``label``."""
        return {"omega_max_rad_s": self.omega_max_rad_s,
                "slew_limit_rad_s2": self.slew_limit_rad_s2, "theta0_rad": self.theta0_rad,
                "label": label}


@dataclass(frozen=True)
class OptimizationResult:
    """An optimised protocol with its predicted metrics.

    Attributes
    ----------
    protocol : Protocol
    metrics : dict
        :func:`~saddlectl.protocols.gaussian.expansion_metrics` from the adaptive propagator.
    solver_objective : float
        J as the optimiser saw it (RK4 covariance, without the smoothing term).
    status : str
        IPOPT's return status.
    iterations : int
    initial_metrics : dict
        Metrics of the initial guess.
    kkt_residual : float
        IPOPT's final primal and dual infeasibility, the larger (its scaled NLP, as it prints them;
        NaN if it ran no iteration).
    """

    protocol: Protocol
    metrics: dict
    solver_objective: float
    status: str
    iterations: int
    initial_metrics: dict
    kkt_residual: float = math.nan


    def as_record(self) -> dict:
        """The result as plain values (the protocol by :meth:`Protocol.as_record`), e.g. for a task."""
        return {"protocol": self.protocol.as_record(), "metrics": dict(self.metrics),
                "solver_objective": self.solver_objective, "status": self.status,
                "iterations": self.iterations, "initial_metrics": dict(self.initial_metrics),
                "kkt_residual": self.kkt_residual}

    @classmethod
    def from_record(cls, record: dict) -> OptimizationResult:
        """The result of an :meth:`as_record` mapping (the metrics as
        :class:`~saddlectl.protocols.gaussian.ExpansionMetrics` again)."""
        return cls(**{**record, "protocol": Protocol.from_record(record["protocol"]),
                      "metrics": ExpansionMetrics(**record["metrics"]),
                      "initial_metrics": ExpansionMetrics(**record["initial_metrics"])})


class CovarianceIntegrator:
    """RK4 sub-steps of the covariance dynamics in units of the initial standard deviations.

    The state is vec P_s (36 entries), P_s = D^-1 P D^-1 with D the initial standard deviations,
    and dP/dt = J P + P J' + Q. With ``quantum=True`` it also carries, as
    :func:`~saddlectl.protocols.coherence.propagate_coherence` does (and for the same reason: at a
    large expansion they cannot be taken from P), the determinant of the (x_a, v_a) block of lab
    axis ``axis`` over its initial value (1 entry), vec P_s^-1 (36) and ln det P_s - ln det P_s(0)
    (1): the coherence length along the axis and the purity without cancellation.

    ``step(carry, theta_a, omega_a, slope, h)`` advances ``carry = [state, tau]`` by h in the
    saddle, tau being the time since the phase start where theta = theta_a + omega_a tau +
    slope tau^2 / 2; ``free_step(state, h)`` advances the state with the light off (free flight:
    gas damping and gas noise only).

    Parameters
    ----------
    lgm : LinearGaussianModel
    covariance0 : ndarray (6, 6)
        Lab covariance at t = 0 [m^2, m^2/s, m^2/s^2].
    quantum : bool
        Carry the determinant, P^-1 and ln det P states.
    axis : int
        Lab axis (0: x, 1: y, 2: z) of the determinant.
    """

    def __init__(self, lgm: LinearGaussianModel, covariance0: np.ndarray, *, quantum: bool = False,
                 axis: int = 0):
        self.lgm = lgm
        self.quantum = quantum
        self.covariance0 = np.asarray(covariance0, float)
        self.scale = np.sqrt(np.diag(self.covariance0))
        self.n_state = 74 if quantum else 36
        d, d_inv = ca.DM(np.diag(self.scale)), ca.DM(np.diag(1.0 / self.scale))
        own = [axis, 3 + axis]
        other = [k for k in range(6) if k not in own]
        # det C_a in SI = det of the scaled block x (s_x s_v)^2; the state is it over det C_a(0)
        c0 = self.covariance0[np.ix_(own, own)]
        unit = float((self.scale[own[0]] * self.scale[own[1]]) ** 2 / np.linalg.det(c0))

        def rhs(a, q, x):
            p = ca.reshape(x[:36], 6, 6)
            ap = a @ p
            parts = [ca.reshape(ap + ap.T + q, 36, 1)]
            if quantum:
                c = p[own, own]
                coupling = a[own, other] @ p[other, own]
                r = coupling + coupling.T + q[own, own]
                adj_r = c[1, 1] * r[0, 0] - c[0, 1] * r[1, 0] - c[1, 0] * r[0, 1] + c[0, 0] * r[1, 1]
                w = ca.reshape(x[37:73], 6, 6)
                wa = w @ a
                parts += [2.0 * ca.trace(a[own, own]) * x[36] + unit * adj_r,
                          ca.reshape(-(wa + wa.T) - w @ q @ w, 36, 1),
                          2.0 * ca.trace(a) + ca.sum1(ca.sum2(w * q))]
            return ca.vertcat(*parts)

        def rk4(f, x, h):
            k1 = f(0.0, x)
            k2 = f(h / 2, x + h / 2 * k1)
            k3 = f(h / 2, x + h / 2 * k2)
            k4 = f(h, x + h * k3)
            return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

        carry = ca.SX.sym("carry", self.n_state + 1)
        theta_a, omega_a, slope, h = (ca.SX.sym(n) for n in ("theta_a", "omega_a", "slope", "h"))
        q_on = d_inv @ ca.DM(lgm.noise) @ d_inv
        tau0 = carry[-1]

        def saddle(dtau, x):
            tau = tau0 + dtau
            a = d_inv @ lgm.casadi_A(theta_a + omega_a * tau + 0.5 * slope * tau**2) @ d
            return rhs(a, q_on, x)

        self.step = ca.Function("rk4_covariance", [carry, theta_a, omega_a, slope, h],
                                [ca.vertcat(rk4(saddle, carry[:-1], h), tau0 + h)])
        state = ca.SX.sym("state", self.n_state)
        a_free = d_inv @ ca.DM(free_jacobian(lgm.model.damping_rate_per_s)) @ d
        q_gas = d_inv @ ca.DM(lgm.gas_noise) @ d_inv
        self.free_step = ca.Function("rk4_free_covariance", [state, h],
                                     [rk4(lambda _, x: rhs(a_free, q_gas, x), state, h)])
        self._folds: dict[tuple[str, int], ca.Function] = {}

    def initial_state(self) -> ca.DM:
        """The state at t = 0: unit-diagonal P_s (and det ratio 1, P_s^-1, log-det change 0)."""
        inv = np.diag(1.0 / self.scale)
        p_s = inv @ self.covariance0 @ inv
        parts = [p_s.ravel(order="F")]
        if self.quantum:
            parts += [[1.0], np.linalg.inv(p_s).ravel(order="F"), [0.0]]
        return ca.DM(np.concatenate(parts))

    def _fold(self, kind: str, n_steps: int) -> ca.Function:
        key = (kind, n_steps)
        if key not in self._folds:
            self._folds[key] = (self.step if kind == "saddle" else self.free_step).fold(n_steps)
        return self._folds[key]

    def advance(self, state, theta_a, omega_a, slope, duration_s, n_steps: int):
        """The state after a saddle phase of ``duration_s`` [s] (numbers or CasADi expressions)."""
        carry = ca.vertcat(state, 0)
        return self._fold("saddle", n_steps)(carry, theta_a, omega_a, slope,
                                             duration_s / n_steps)[:-1]

    def advance_free(self, state, duration_s, n_steps: int):
        """The state after ``duration_s`` [s] with the light off (numbers or CasADi expressions)."""
        return self._fold("free", n_steps)(state, duration_s / n_steps)

    def unrolled(self, n_steps: int, duration_s: float) -> ca.Function:
        """A saddle phase of fixed duration [s] in ``n_steps`` RK4 sub-steps, unrolled into one SX
        function ``(state, theta_a, omega_a, slope) -> state`` (cheap exact Hessians of the chained
        intervals)."""
        h = duration_s / n_steps
        x = ca.SX.sym("x", self.n_state)
        theta_a, omega_a, slope = ca.SX.sym("theta_a"), ca.SX.sym("omega_a"), ca.SX.sym("slope")
        carry = ca.vertcat(x, 0)
        for _ in range(n_steps):
            carry = self.step(carry, theta_a, omega_a, slope, h)
        return ca.Function("interval", [x, theta_a, omega_a, slope], [carry[:-1]])

    def unrolled_free(self, n_steps: int, duration_s: float) -> ca.Function:
        """Free flight of fixed duration [s] in ``n_steps`` RK4 sub-steps: ``state -> state`` (SX)."""
        x = ca.SX.sym("x", self.n_state)
        out = x
        for _ in range(n_steps):
            out = self.free_step(out, duration_s / n_steps)
        return ca.Function("free_flight", [x], [out])

    def covariance(self, state):
        """The lab covariance in SI, ``D P_s D`` symmetrised, of a state (CasADi)."""
        d = ca.DM(np.diag(self.scale))
        p_s = ca.reshape(state[:36], 6, 6)
        return d @ (0.5 * (p_s + p_s.T)) @ d

    def det_ratio(self, state):
        """det C_a / det C_a(0) of the axis's (x_a, v_a) block (``quantum`` states only)."""
        return state[36]

    def log_det_change(self, state):
        """ln det P - ln det P(0) (``quantum`` states only)."""
        return state[73]


def _steps_for(duration_s: float, omega_max: float, lgm: LinearGaussianModel,
               max_step: float = MAX_PHASE_STEP) -> int:
    fastest = 2.0 * omega_max + lgm.series.rate_scale_rad_s
    return max(4, math.ceil(duration_s * fastest / max_step))


def _integrator(lgm: LinearGaussianModel, setup: ProblemSetup) -> CovarianceIntegrator:
    """The RK4 integrator of the problem, with the quantum states when the objective needs them."""
    obj = setup.objective
    if obj.purity_floor > 0 and obj.purity_floor >= _initial_purity(lgm, setup):
        raise ConfigError(f"objective.purity_floor: got {obj.purity_floor!r}, expected below the "
                          f"initial purity {_initial_purity(lgm, setup):.6g}")
    return CovarianceIntegrator(lgm, setup.covariance0, quantum=obj.quantum, axis=obj.lab_axis or 0)


def _initial_purity(lgm: LinearGaussianModel, setup: ProblemSetup) -> float:
    """Purity Tr rho^2 of the three-axis state at t = 0."""
    return float(CoherencePropagation.from_covariances(
        [0.0], [setup.covariance0], mass_kg=lgm.mass_kg).purity()[0])


def _symbolic_objective(lgm: LinearGaussianModel, setup: ProblemSetup, integ: CovarianceIntegrator,
                        state):
    """(J, constraints g <= 1) of a final state in CasADi (the terms of expansion_metrics).

    g holds P_esc / p_max and, with a purity floor, ln(purity(0) / purity(T)) / ln(purity(0) /
    floor) (the purity is (hbar / 2m)^3 / sqrt(det P)).
    """
    obj = setup.objective
    p_final = integ.covariance(state)
    j = objective_value(obj, setup.covariance0, p_final, xp=ca,
                        det_ratio=integ.det_ratio(state) if obj.quantity == "coherence" else None)
    radius = obj.linear_fraction * peak_separation_m(lgm.model)
    p_esc = transverse_escape_probability(p_final[0, 0], p_final[0, 1], p_final[1, 1], radius,
                                          xp=ca)
    g = [p_esc / obj.escape_probability_max]
    if obj.purity_floor > 0:
        g.append(0.5 * integ.log_det_change(state)
                 / math.log(_initial_purity(lgm, setup) / obj.purity_floor))
    return j, ca.vertcat(*g)


def orientation_targets(lgm: LinearGaussianModel, direction_rad: float, lo: float, hi: float):
    """Final saddle angles theta(T) in [lo, hi] [rad] that put the inverted axis along beta.

    For the round saddle the lab stiffness block is R(theta) diag(k_x', k_y') R(theta)', so the
    inverted axis lies at theta + phi_inv(0) (mod pi); the targets are beta - phi_inv(0) + k pi.
    """
    base = direction_rad - lgm.inverted_axis_angle(0.0)
    k = np.arange(math.ceil((lo - base) / math.pi), math.floor((hi - base) / math.pi) + 1)
    return base + k * math.pi


def _ipopt_options(max_iter: int, verbose: bool, exact_hessian: bool = False,
                   tol: float = 1e-8) -> dict:
    options = {"ipopt.max_iter": max_iter, "ipopt.print_level": 5 if verbose else 0,
               "print_time": False, "ipopt.sb": "yes", "ipopt.tol": tol,
               "ipopt.acceptable_tol": 1e-5,
               # IPOPT backtracks from trial points where the covariance is not finite (a
               # negative dwell, say); CasADi's warning for each of them is noise to a user
               "show_eval_warnings": False,
               # bounds on single variables (dwell times >= 0, 0 <= Omega <= Omega_max) become
               # IPOPT bounds, which its iterates honour: a negative dwell integrates backwards
               # through the inverted potential and its covariance overflows
               "detect_simple_bounds": True}
    if not exact_hessian:
        # single shooting through thousands of RK4 sub-steps: exact Hessians cost more than they save
        options["ipopt.hessian_approximation"] = "limited-memory"
    return options


def _finish(lgm, setup, protocol, solver_objective, stats, initial_protocol) -> OptimizationResult:
    def metrics(pr):
        return predicted_metrics(lgm, setup.objective, pr, setup.covariance0)

    history = stats.get("iterations") or {}
    residuals = [history[key][-1] for key in ("inf_pr", "inf_du") if history.get(key)]
    return OptimizationResult(protocol.check(), metrics(protocol), float(solver_objective),
                              str(stats.get("return_status", "")), int(stats.get("iter_count", 0)),
                              metrics(initial_protocol),
                              float(max(residuals)) if residuals else math.nan)


# ---------------------------------------------------------------------- optimal switching
def _switching_problem(lgm, setup, levels, release: bool):
    """Symbolic J(d), constraints g(d) <= 1 and theta(T)(d) for the given levels.

    d holds the dwell times at the levels and, with ``release``, last the free flight after the
    light goes off (from a time at rest, Omega = 0, up to T).
    """
    integ = _integrator(lgm, setup)
    slew = setup.slew_limit_rad_s2
    switch_durations = np.abs(np.diff(levels)) / slew
    free = setup.duration_s - switch_durations.sum()
    if free <= 0:
        raise ConfigError(f"levels: the switches alone take {switch_durations.sum():.6g} s, more "
                          f"than duration_s = {setup.duration_s:.6g} s")
    dwell = ca.MX.sym("dwell", len(levels) + int(release))
    state = integ.initial_state()
    theta = setup.theta0_rad
    for i, level in enumerate(levels):
        if i > 0:
            slope = math.copysign(slew, level - levels[i - 1])
            tau = switch_durations[i - 1]
            state = integ.advance(state, theta, levels[i - 1], slope, tau,
                                  _steps_for(tau, max(levels), lgm))
            theta = theta + levels[i - 1] * tau + 0.5 * slope * tau**2
        # the Jacobian turns at 2 Omega: the sub-steps for the longest dwell at this level
        state = integ.advance(state, theta, level, 0.0, dwell[i], _steps_for(free, level, lgm))
        theta = theta + level * dwell[i]
    if release:
        state = integ.advance_free(state, dwell[-1], _steps_for(free, 0.0, lgm))
    j, g = _symbolic_objective(lgm, setup, integ, state)
    return ca.Function("switching", [dwell], [j, g, theta]), free


def _oriented_candidates(levels, free, targets, theta_of, grid_points):
    """Dwell vectors on the simplex sum = free that meet one of the orientation targets.

    A grid over the simplex, each point moved onto the nearest target by changing the dwell at
    the first level (theta is linear in the dwells) and the last (Omega = 0) dwell to keep the sum.
    """
    k = len(levels)
    out = []
    for c in itertools.product(range(grid_points + 1), repeat=k - 1):
        if sum(c) > grid_points:
            continue
        d = np.array([*c, grid_points - sum(c)], float) / grid_points * free
        theta = theta_of(d)
        target = targets[np.argmin(np.abs(targets - theta))]
        d[0] += (target - theta) / levels[0]
        d[-1] = free - d[:-1].sum()
        if np.all(d >= 0):
            out.append((d, target))
    return out


def optimal_switching(lgm: LinearGaussianModel, setup: ProblemSetup, levels_rad_s, *,
                      release: bool = False, grid_points: int = 24, starts: int = 4,
                      max_iter: int = 200, verbose: bool = False) -> OptimizationResult:
    """Optimal dwell (switching) times of a bang-bang sequence through ``levels_rad_s``.

    The orientation constraint theta(T) = target is linear in the dwell times; candidates on it
    from a grid over the dwell simplex are ranked by J (plus a penalty above the constraint
    bounds) and the best ``starts`` are refined with IPOPT.

    Parameters
    ----------
    levels_rad_s : sequence of floats
        Omega levels [rad/s]: the first must be ``omega0``, the last 0. Between levels Omega
        changes at the slew limit.
    release : bool
        Optimise a light-off time as well: once at rest (the last level, 0) the light may be
        switched off for a free flight to T (gas only; the protocol's ``light_off_s``).
    grid_points : int
        Resolution of the grid over the dwell simplex (per free dimension).
    starts : int
        Number of IPOPT refinements.

    Returns
    -------
    OptimizationResult
    """
    levels = [float(v) for v in levels_rad_s]
    if len(levels) < 2 or not math.isclose(levels[0], setup.omega0_rad_s, rel_tol=1e-12) \
            or levels[-1] != 0.0 or levels[0] <= 0:
        raise ConfigError(f"levels: got {levels}, expected omega0 = {setup.omega0_rad_s:.6g} "
                          "first, 0 last and at least two levels")
    if any(not 0 <= v <= setup.omega_max_rad_s for v in levels):
        raise ConfigError(f"levels: got {levels}, expected values within [0, omega_max]")
    evaluate, free = _switching_problem(lgm, setup, levels, release)
    theta_fn = ca.Function("theta_T", [evaluate.mx_in(0)], [evaluate(evaluate.mx_in(0))[2]])

    def theta_of(d):
        return float(theta_fn(d))

    n_var = len(levels) + int(release)
    zeros = np.zeros(n_var - 1)
    lo, hi = theta_of(np.r_[zeros, free]), theta_of(np.r_[free, zeros])
    targets = orientation_targets(lgm, setup.objective.direction_rad, lo, hi)
    if targets.size == 0:
        raise ConfigError("levels: no dwell times reach the required final orientation; "
                          "lengthen duration_s")
    cands = _oriented_candidates([*levels, 0.0] if release else levels, free, targets, theta_of,
                                 grid_points)
    if not cands:
        raise ConfigError("levels: no dwell times on the grid reach the required final orientation; "
                          "lengthen duration_s or refine grid_points")
    dmat = np.array([c[0] for c in cands]).T
    js, gs, _ = (np.array(v) for v in evaluate.map(dmat.shape[1], "thread", 2)(dmat))
    js = js.ravel()
    excess = np.sum(np.maximum(gs - 1.0, 0.0), axis=0)
    score = np.where(excess == 0.0, js, js + 1e3 * excess)
    # the best grid candidate is oriented (and admissible when any is): keep it unless IPOPT
    # improves on it
    first = int(np.argmin(score))
    best = (bool(excess[first] == 0.0), float(js[first]), dmat[:, first].copy(),
            {"return_status": "grid candidate (IPOPT did not improve it)", "iter_count": 0},
            dmat[:, first])
    for start in np.argsort(score)[:starts]:
        opti = ca.Opti()
        x = opti.variable(n_var)  # the dwell times in units of the free time (IPOPT's scale)
        d = free * x
        opti.subject_to(x >= 0)
        opti.subject_to(ca.sum1(x) == 1)
        jd, gd, thetad = evaluate(d)
        opti.subject_to(gd <= 1.0)
        opti.subject_to(thetad - cands[start][1] == 0)
        opti.minimize(jd)
        opti.set_initial(x, dmat[:, start] / free)
        opti.solver("ipopt", _ipopt_options(max_iter, verbose))
        try:
            sol = opti.solve()
        except RuntimeError:
            sol = opti.debug
        value = float(sol.value(jd))
        d_sol = np.asarray(sol.value(d), float).ravel()
        valid = (sol.stats()["success"] and np.all(np.isfinite(d_sol))
                 and np.all(d_sol >= -1e-7 * free) and math.isfinite(value))  # bound relaxation
        feasible = valid and bool(np.all(np.asarray(sol.value(gd)) <= 1.0 + 1e-6))
        # a certified point at the grid candidate's value (rounding apart) replaces it
        slack = 0.0 if best[3]["iter_count"] else 1e-9 * (1.0 + abs(best[1]))
        if valid and (feasible, -value) > (best[0], -(best[1] + slack)):
            best = (feasible, value, np.maximum(d_sol, 0.0), sol.stats(), dmat[:, start])
    _, value, d_opt, stats, d0 = best
    d_opt[-1] = free - d_opt[:-1].sum()
    label = f"switching through {len(levels)} levels"
    kwargs = setup.protocol_kwargs(label)
    protocol = _switching_protocol(levels, d_opt, release, setup, kwargs)
    initial = _switching_protocol(levels, d0, release, setup, kwargs)
    return _finish(lgm, setup, protocol, value, stats, initial)


def _switching_protocol(levels, d, release: bool, setup: ProblemSetup, kwargs) -> Protocol:
    """The protocol of dwell times d (with ``release``, d[-1] is the free flight to T)."""
    if not release:
        return Protocol.switching(levels, d, **kwargs)
    dwell = np.array(d[:len(levels)], float)
    dwell[-1] += d[-1]  # at rest up to T; the light goes off d[-1] before T
    if d[-1] <= 0:
        return Protocol.switching(levels, dwell, **kwargs)
    light_off = setup.duration_s - float(d[-1])
    kwargs = {**kwargs, "label": f"{kwargs['label']}, light off at {light_off * 1e6:.4g} us"}
    return Protocol.switching(levels, dwell, light_off_s=light_off, **kwargs)


# ---------------------------------------------------------------------- smooth ramps
def optimal_ramp(lgm: LinearGaussianModel, setup: ProblemSetup, *, intervals: int = 60,
                 initial: Protocol | None = None, smoothing_weight: float = 0.1,
                 max_iter: int = 500, rk4_step: float = MAX_PHASE_STEP,
                 exact_hessian: bool = False, verbose: bool = False) -> OptimizationResult:
    """Smooth optimal stop by direct single shooting on the covariance dynamics.

    Parameters
    ----------
    intervals : int
        About N intervals of piecewise-constant dOmega/dt on [0, T]; the grid contains the knots
        of the initial guess, so the guess is represented exactly (and stays oriented).
    initial : Protocol, optional
        Initial guess (e.g. the optimal switching protocol). Default: hold Omega0, then ramp at
        half the slew limit, oriented, the hold chosen by a search on J.
    smoothing_weight : float
        Weight of the mean squared change of dOmega/dt / slew between intervals, added to J:
        keeps the ramp smooth (without it the optimum chatters at the slew limit).
    rk4_step : float
        RK4 sub-step times the fastest rate (accuracy of the optimiser's covariance; the result
        is re-evaluated with the adaptive propagator either way).
    exact_hessian : bool
        IPOPT with the exact Hessian of the expanded problem instead of quasi-Newton (L-BFGS with
        :data:`LBFGS_HISTORY` pairs). Both meet :data:`RAMP_TOLERANCE`; the exact Hessian costs
        ~0.3 s per iteration and its symbolic construction ~40 s for the ``expansion_ramp`` study,
        against ~15 s in all for quasi-Newton, and may reach a different local optimum.

    Returns
    -------
    OptimizationResult
    """
    if intervals < 2:
        raise ConfigError(f"intervals: got {intervals!r}, expected at least 2")
    n = intervals
    slew = setup.slew_limit_rad_s2
    if initial is None:
        initial = _hold_then_ramp_guess(lgm, setup)
    # with a light-off time in the warm start the ramp stops the rotation by then (free flight after)
    light_off = getattr(initial, "light_off_s", None)
    t_ramp = setup.duration_s if light_off is None else float(light_off)
    knots = initial.times_s[initial.times_s < t_ramp]
    grid = _grid_through_knots(np.r_[knots, t_ramp], n)
    n = grid.size - 1
    h = np.diff(grid)
    u0 = np.clip(np.diff(initial.omega(grid)) / h, -slew, slew)
    guess_omega = setup.omega0_rad_s + np.concatenate([[0.0], np.cumsum(u0 * h)])
    guess = _ramp_protocol(grid, guess_omega, setup, light_off, "initial guess")
    integ = _integrator(lgm, setup)
    intervals_fn = {}
    for length in np.unique(np.round(h, 15)):
        steps = _steps_for(length, setup.omega_max_rad_s, lgm, rk4_step)
        intervals_fn[length] = integ.unrolled(steps, float(length))

    opti = ca.Opti()
    # the variables are Omega at the interior nodes / Omega_max (simple bounds); the slopes are
    # linear in them with two entries per row, so IPOPT's constraint Jacobian takes a few reverse
    # sweeps through the covariance instead of one forward sweep per variable
    w = opti.variable(n - 1)
    opti.subject_to(opti.bounded(0, w, 1))
    omega = ca.vertcat(setup.omega0_rad_s, setup.omega_max_rad_s * w, 0)
    v = (omega[1:] - omega[:-1]) / (slew * h)  # dOmega/dt / slew
    opti.subject_to(opti.bounded(-1, v, 1))
    theta = [setup.theta0_rad]
    for k in range(n):  # Omega is linear on each interval: theta is its exact integral
        theta.append(theta[-1] + 0.5 * h[k] * (omega[k] + omega[k + 1]))
    # single shooting: the covariance chained through the unrolled RK4 intervals (a smooth function
    # of the n - 1 node values alone; node covariances as variables, even as Cholesky factors, made
    # the Hessian singular where the covariance is nearly so and IPOPT crawled)
    state = integ.initial_state()
    for k in range(n):
        interval = intervals_fn[np.round(h[k], 15)]
        state = interval(state, theta[k], omega[k], slew * v[k])
    if light_off is not None and setup.duration_s > t_ramp:
        flight = setup.duration_s - t_ramp
        state = integ.unrolled_free(_steps_for(flight, 0.0, lgm, rk4_step), flight)(state)
    j, g = _symbolic_objective(lgm, setup, integ, state)
    opti.subject_to(g <= 1.0)
    # final orientation: the target nearest to the initial guess's final angle
    target = orientation_targets(lgm, setup.objective.direction_rad,
                                 guess.final_theta_rad - math.pi / 2,
                                 guess.final_theta_rad + math.pi / 2)[0]
    opti.subject_to(theta[-1] - target == 0)
    opti.minimize(j + smoothing_weight * ca.sumsqr(ca.diff(v)) / n)
    opti.set_initial(w, guess_omega[1:-1] / setup.omega_max_rad_s)
    options = _ipopt_options(max_iter, verbose, exact_hessian=exact_hessian, tol=RAMP_TOLERANCE)
    options["expand"] = True  # SX: cheap evaluations of the chained intervals and their derivatives
    if not exact_hessian:
        options["ipopt.limited_memory_max_history"] = LBFGS_HISTORY
    opti.solver("ipopt", options)
    try:
        sol = opti.solve()
    except RuntimeError:
        sol = opti.debug
    nodes = np.asarray(sol.value(omega), float).ravel()
    stats = opti.stats()
    solver_j = float(sol.value(j))
    if not (np.all(np.isfinite(nodes)) and math.isfinite(solver_j)):  # keep the warm start
        nodes, solver_j = guess_omega, math.nan
        stats = {**stats, "return_status": f"{stats.get('return_status')} (kept the initial guess)"}
    # 0 <= Omega <= Omega_max exactly: remove the solver's bound residual (~1e-9 of the bound)
    protocol_omega = np.clip(nodes, 0.0, setup.omega_max_rad_s)
    label = f"smooth ramp N={n}" + ("" if light_off is None else
                                    f", light off at {light_off * 1e6:.4g} us")
    if np.max(np.abs(np.diff(protocol_omega) / h)) > slew:  # clipping moved a knot: rescale
        protocol_omega = _limit_slopes(grid, protocol_omega, slew)
    protocol = _ramp_protocol(grid, protocol_omega, setup, light_off, label)
    return _finish(lgm, setup, protocol, solver_j, stats, guess)


def _ramp_protocol(grid, omega, setup: ProblemSetup, light_off, label: str) -> Protocol:
    """Omega on the ramp grid, at rest from its end to T, the light off at ``light_off`` [s]."""
    if grid[-1] < setup.duration_s:
        grid, omega = np.r_[grid, setup.duration_s], np.r_[omega, 0.0]
    extra = {} if light_off is None else {"light_off_s": float(light_off)}
    return Protocol(grid, omega, **setup.protocol_kwargs(label), **extra)


def _grid_through_knots(knots: np.ndarray, n: int) -> np.ndarray:
    """About n intervals on [0, T] that contain the knots (each knot interval split evenly)."""
    lengths = np.diff(knots)
    counts = np.maximum(1, np.round(n * lengths / lengths.sum()).astype(int))
    pieces = [np.linspace(a, b, c + 1)[:-1] for a, b, c in zip(knots[:-1], knots[1:], counts,
                                                                 strict=True)]
    return np.concatenate([*pieces, knots[-1:]])


def _limit_slopes(grid, omega, slew):
    out = omega.copy()
    for k in range(1, out.size):
        step = slew * (grid[k] - grid[k - 1])
        out[k] = np.clip(out[k], out[k - 1] - step, out[k - 1] + step)
    out[-1] = 0.0
    return out


def _hold_then_ramp_guess(lgm, setup) -> Protocol:
    """Hold Omega0, ramp to 0 at half the slew limit, oriented; the hold by a search on J."""
    ramp = 2.0 * setup.omega0_rad_s / setup.slew_limit_rad_s2
    if ramp >= setup.duration_s:
        ramp = setup.omega0_rad_s / setup.slew_limit_rad_s2
    w0 = setup.omega0_rad_s
    start = setup.theta0_rad + w0 * ramp / 2  # theta(T) for hold = 0
    targets = orientation_targets(lgm, setup.objective.direction_rad, start,
                                  start + w0 * (setup.duration_s - ramp))
    best = None
    for target in targets:
        hold = (target - start) / w0
        ts = np.array([0.0, hold, hold + ramp, setup.duration_s])
        ws = np.array([w0, w0, 0.0, 0.0])
        keep = np.concatenate([[True], np.diff(ts) > 1e-15])
        pr = Protocol(ts[keep], ws[keep], **setup.protocol_kwargs("hold then ramp"))
        m = predicted_metrics(lgm, setup.objective, pr, setup.covariance0, rtol=1e-7)
        score = m["objective_J"] + 1e3 * max(
            0.0, m["escape_probability"] / setup.objective.escape_probability_max - 1.0)
        if best is None or score < best[0]:
            best = (score, pr)
    if best is None:
        raise ConfigError("duration_s: too short to reach the required final orientation")
    return best[1]

