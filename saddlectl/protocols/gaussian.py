"""Linear-Gaussian prediction of a rotation protocol in the lab frame.

About the on-axis equilibrium s_eq = (0, 0, z_eq, 0, 0, 0) (an equilibrium for every saddle angle),
the lab-frame deviation obeys ds = J(theta(t)) s dt + dW with the Jacobian J(theta) of the CasADi
lab dynamics (:class:`saddlectl.stability.lab_frame.JacobianSeries`, exact in cos/sin 2 theta) and
white velocity noise of intensity Q = diag(0, 0, 0, S_F / m^2) (two-sided force PSD S_F per lab
axis: gas and photon recoil). Mean and covariance obey

    dm/dt = J m,    dP/dt = J P + P J' + Q     (differential Lyapunov equation),

integrated here with an adaptive Dormand–Prince 8(5,3) scheme on the exact theta(t) of the protocol.
A released protocol (``light_off_s`` = t_off, the light switched off) is integrated in two pieces,
restarted at t_off from the state there: from then on the particle flies freely, J = the
free-particle Jacobian (:func:`saddlectl.protocols.coherence.free_jacobian`, gas damping only) and
Q the gas noise alone (no photon recoil).

Objectives (:func:`expansion_metrics`): the position spread along a lab direction beta at T and
across it, the axial spread, the probability that the transverse radius exceeds a stated fraction
of the peak separation (exact for a 2-D Gaussian, :func:`transverse_escape_probability`) and the
orientation of the inverted axis once the rotation has stopped.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np
import scipy.constants as sc
from scipy import integrate

from saddlectl.control.lqg import design_lti_lqg, rotation_averaged
from saddlectl.errors import ConfigError, SolverError
from saddlectl.frames import frame_transform
from saddlectl.linalg.gaussian_samples import gaussian_samples
from saddlectl.physics.setup_noise import force_noise_psd
from saddlectl.protocols.coherence import free_jacobian, protocol_coherence, velocity_noise
from saddlectl.quantum.gaussian_states import ground_state
from saddlectl.quantum.normal_modes import normal_modes
from saddlectl.results import MappingResult
from saddlectl.simulator.analysis import stationary_covariance
from saddlectl.simulator.plant import gaussian_tweezer_frequencies
from saddlectl.stability.lab_frame import linearization

#: angular quadrature points of the escape probability (periodic trapezoid rule: converges
#: geometrically; 64 points give 1e-12 for axis ratios up to ~100)
ESCAPE_QUADRATURE = 64


class Propagation(NamedTuple):
    """Lab-frame means and covariances of the linear-Gaussian state at the requested times."""

    #: means (n_times, 6) [m, m/s]
    means: np.ndarray
    #: symmetrised covariances (n_times, 6, 6) [m^2, m^2/s, m^2/s^2]
    covariances: np.ndarray


class LinearGaussianModel:
    """The lab-frame linear-Gaussian model of one :class:`~saddlectl.model.TrapModel`.

    Parameters
    ----------
    model : TrapModel
    recoil : bool, optional
        Include photon-recoil force noise (default: the setup's ``forces.photon_recoil``).

    Attributes
    ----------
    noise : ndarray (6, 6)
        Q [m^2/s^3] with the light on (gas, and recoil per ``recoil``).
    gas_noise : ndarray (6, 6)
        Q [m^2/s^3] of the gas alone (the light off).
    """

    def __init__(self, model, recoil: bool | None = None):
        if model.setup.beam.ellipticity:
            raise ConfigError("beam.ellipticity: protocols assume the ideal (round) saddle; got "
                              f"{model.setup.beam.ellipticity!r}, expected 0")
        self.model = model
        self.series = linearization(model).series(0.0)
        self.mass_kg = model.mass_kg
        self.equilibrium = np.asarray(model.equilibrium_state, float)
        self.force_psd = force_noise_psd(model, recoil) * np.ones(3)
        self.noise = velocity_noise(self.force_psd, self.mass_kg)
        self.gas_noise = velocity_noise(force_noise_psd(model, recoil=False), self.mass_kg)
        self.input_matrix = np.vstack([np.zeros((3, 3)), np.eye(3) / self.mass_kg])

    # ------------------------------------------------------------------ dynamics
    def A(self, theta_rad) -> np.ndarray:
        """J(theta_rad), shape ``(*theta_rad.shape, 6, 6)`` [1/s, 1/s^2]."""
        return self.series(theta_rad)

    def casadi_A(self, theta_rad):
        """J(theta_rad) as a CasADi expression of a symbolic angle (same Fourier series)."""
        out = ca.DM(self.series.base)
        for m, c, s in zip(self.series.harmonics, self.series.cos, self.series.sin, strict=True):
            out = out + ca.DM(c) * ca.cos(m * theta_rad) + ca.DM(s) * ca.sin(m * theta_rad)
        return out

    def inverted_axis_angle(self, theta_rad: float) -> float:
        """Lab angle [rad, in [0, pi)] of the expanding (negative-stiffness) transverse axis at rest.

        From the eigenvectors of the transverse stiffness block of J(theta) (Omega = 0).
        """
        block = self.A(np.asarray(theta_rad, float))[3:5, :2]
        values, vectors = np.linalg.eigh(0.5 * (block + block.T))
        if values[-1] <= 0:
            raise SolverError("the saddle has no inverted transverse axis at rest")
        v = vectors[:, -1]
        return float(math.atan2(v[1], v[0]) % math.pi)

    def inverted_rate_per_s(self) -> float:
        """Growth rate kappa [1/s] of the position along the inverted axis at Omega = 0 (undamped)."""
        block = self.A(np.asarray(0.0))[3:5, :2]
        return float(math.sqrt(np.max(np.linalg.eigvalsh(0.5 * (block + block.T)))))

    # ------------------------------------------------------------------ initial states
    def initial_covariance(self, omega_rad_s: float, theta_rad: float = 0.0, *,
                           kind: str = "lqg", temperature_K: float | None = None,
                           input_weight: float = 100.0) -> np.ndarray:
        """Lab-frame covariance (6 x 6) [m^2, m^2/s, m^2/s^2] of the state the protocol starts from.

        Parameters
        ----------
        omega_rad_s, theta_rad : float
            Rotation rate and saddle angle at t = 0.
        kind : {"lqg", "thermal", "tweezer", "ground"}
            ``ground``: the ground state of every normal mode of the rotating-frame Hamiltonian
            (:func:`saddlectl.quantum.gaussian_states.ground_state`, symmetrised covariance);
            ``lqg``: stationary state of the rotating trap under the LTI LQG feedback of
            :func:`~saddlectl.control.lqg.design_lti_lqg` (switched off at t = 0);
            ``thermal``: stationary state of the free rotating trap coupled to a bath at
            ``temperature_K`` (gas noise scaled by temperature_K / T_gas);
            ``tweezer``: the simulator's default, the thermal state of the Gaussian tweezer.
        """
        if kind == "tweezer":
            kt_m = sc.k * self.model.temperature_K / self.mass_kg
            sigma = np.sqrt(kt_m) / gaussian_tweezer_frequencies(self.model)
            return np.diag(np.concatenate([sigma**2, [kt_m] * 3]))
        if kind == "ground":
            modes = normal_modes(self.model, omega_rad_s)
            return ground_state(modes, theta_rad=theta_rad).state_covariance(frame="lab")
        if kind == "lqg":
            design = design_lti_lqg(self.model, omega_rad_s, input_weight=input_weight)
            p_rot = design.closed_loop_covariance()[:6, :6]
        elif kind == "thermal":
            if temperature_K is None or temperature_K <= 0:
                raise ConfigError(f"initial.temperature_K: got {temperature_K!r}, expected a "
                                  "positive temperature for kind 'thermal'")
            a, b = self.model.rotating_frame_matrices(omega_rad_s)
            gas = force_noise_psd(self.model, recoil=False) * np.ones(3)
            w = b @ np.diag(rotation_averaged(gas)) @ b.T
            p_rot = stationary_covariance(a, w) * temperature_K / self.model.temperature_K
        else:
            raise ConfigError(f"initial.kind: got {kind!r}, expected lqg, thermal, tweezer or ground")
        t = frame_transform(theta_rad, omega_rad_s)
        return t @ p_rot @ t.T

    def sample_initial_states(self, covariance: np.ndarray, n: int, seed) -> np.ndarray:
        """(n, 6) lab states about the equilibrium drawn from N(0, covariance)."""
        return gaussian_samples(covariance, n, seed=np.random.default_rng(seed), mean=self.equilibrium)

    # ------------------------------------------------------------------ propagation
    def propagate(self, protocol, times_s, covariance0: np.ndarray, mean0=None, *,
                  rtol: float = 1e-10) -> Propagation:
        """Mean and covariance of the lab-frame deviation at ``times_s`` (sorted, within [0, T']).

        Beyond the protocol's end, Omega stays at its last value (0 for a stopping ramp). When
        the protocol has a light-off time (``light_off_s``, t_off), the integration stops at t_off
        and restarts there from the state reached, with the free-particle Jacobian
        (:func:`~saddlectl.protocols.coherence.free_jacobian` of the gas damping) and the gas noise
        :attr:`gas_noise` (no recoil); the same tolerances on both pieces.

        Returns
        -------
        means : ndarray (n, 6)
            [m, m/s].
        covariances : ndarray (n, 6, 6)
            [m^2, m^2/s, m^2/s^2].
        """
        times = np.asarray(times_s, float)
        if times.ndim != 1 or np.any(np.diff(times) < 0) or times[0] < 0:
            raise ConfigError("propagate: times must be sorted and non-negative")
        m0 = np.zeros(6) if mean0 is None else np.asarray(mean0, float)
        scale = np.sqrt(np.maximum(np.diag(covariance0), 1e-300))
        inv = 1.0 / scale

        def rhs_of(a_scaled, q_scaled):
            def rhs(t, y):
                a = a_scaled(t)
                p = y[6:].reshape(6, 6)
                ap = a @ p
                return np.concatenate([a @ y[:6], (ap + ap.T + q_scaled).ravel()])
            return rhs

        lit = rhs_of(lambda t: inv[:, None] * self.A(protocol.theta(t)) * scale[None, :],
                     inv[:, None] * self.noise * inv[None, :])
        free_scaled = inv[:, None] * free_jacobian(self.model.damping_rate_per_s) * scale[None, :]
        dark = rhs_of(lambda t: free_scaled, inv[:, None] * self.gas_noise * inv[None, :])
        off = getattr(protocol, "light_off_s", None)
        off = math.inf if off is None else max(float(off), 0.0)

        y0 = np.concatenate([m0 * inv, (inv[:, None] * covariance0 * inv[None, :]).ravel()])
        sol_y = np.repeat(y0[:, None], times.size, axis=1)
        # the Jacobian turns at 2 Omega: bound the step by a fraction of the fastest rate
        fastest = 2 * float(np.max(protocol.omega_rad_s)) + self.series.rate_scale_rad_s
        # one integration per piece (light on, then off), restarted from the state at the break
        edges = [0.0, *([off] if 0.0 < off < times[-1] else []), float(times[-1])]
        y = y0
        for a, b in itertools.pairwise(edges):
            if b <= a:
                continue
            inside = (times > a) & (times < b)
            sol = integrate.solve_ivp(lit if a < off else dark, (a, b), y, method="DOP853",
                                      t_eval=np.r_[times[inside], b], rtol=rtol,
                                      atol=rtol * 1e-3, max_step=1.0 / fastest)
            if not sol.success:
                raise SolverError(f"covariance propagation failed: {sol.message}")
            sol_y[:, inside] = sol.y[:, :-1]
            sol_y[:, times == b] = sol.y[:, -1:]
            y = sol.y[:, -1]
        means = sol_y[:6].T * scale
        covs = sol_y[6:].T.reshape(-1, 6, 6) * scale[None, :, None] * scale[None, None, :]
        return Propagation(means, 0.5 * (covs + covs.transpose(0, 2, 1)))


# ---------------------------------------------------------------------- objectives
def transverse_escape_probability(sxx, sxy, syy, radius_m, *, xp=np):
    """P(x^2 + y^2 > R^2) for a zero-mean 2-D Gaussian of covariance [[sxx, sxy], [sxy, syy]].

    Exact: with the Cholesky factor L (Sigma = L L') write (x, y) = rho L e_psi, where psi is
    uniform and rho^2 / 2 is a unit exponential variable; then |r|^2 = rho^2 q(psi) with
    q = e_psi' L' L e_psi and P = (1 / 2 pi) int_0^{2 pi} exp(-R^2 / (2 q(psi))) dpsi.
    The integrand is smooth and periodic even for extreme axis ratios (it only narrows to a width
    ~ sqrt(lambda_max) / R when the probability is tiny), so the trapezoid rule with
    :data:`ESCAPE_QUADRATURE` points converges geometrically. ``xp`` is ``numpy`` or ``casadi``
    (the optimisers differentiate it).
    """
    a2 = sxx
    b = sxy / xp.sqrt(sxx)
    c2 = syy - b * b  # = det / sxx >= 0
    if xp is np:  # rounding can make it slightly negative for nearly singular covariances
        c2 = np.maximum(c2, 0.0)
    c = xp.sqrt(c2)
    total = 0
    for k in range(ESCAPE_QUADRATURE):
        psi = 2 * math.pi * k / ESCAPE_QUADRATURE
        cs, sn = math.cos(psi), math.sin(psi)
        q = (a2 + b * b) * cs * cs + 2 * b * c * cs * sn + c2 * sn * sn
        total = total + xp.exp(-0.5 * radius_m**2 / q)
    return total / ESCAPE_QUADRATURE


#: what an expansion objective maximises along the chosen direction (:class:`ExpansionObjective`)
QUANTITIES = ("spread", "coherence")


@dataclass(frozen=True)
class ExpansionObjective:
    """What an expansion protocol is judged by (all optimisers minimise the same J).

    J = -ln(g_beta) + w_perp ln(s_perp(T)/s_perp(0)) + w_z ln(s_z(T)/s_z(0))
    subject to P(|r_perp(T)| > f l_peak) <= p_max, to the purity floor and to the final
    orientation: the inverted axis at rest points along beta (theta(T) = beta - phi_inv(0) mod pi).
    g_beta is the gain of the maximised quantity: the position standard deviation along the lab
    direction beta, s_beta(T)/s_beta(0) (``quantity="spread"``), or the coherence length along it,
    xi_beta(T)/xi_beta(0) with xi = sqrt(2) hbar s_beta / sqrt(m^2 det C_beta), C_beta the
    covariance of (x_beta, v_beta) (``quantity="coherence"``;
    :meth:`saddlectl.quantum.gaussian_states.GaussianState.coherence_length_m`). s are the position
    standard deviations along beta, across it and along z, l_peak the separation of the bright
    peaks (2 x' of the peak). Without the orientation constraint a misalignment delta projects the
    expanding axis onto the perpendicular one, which then grows by delta times the expansion
    factor: at an expansion of 10^3 the saddle must stop within ~1 mrad.

    Attributes
    ----------
    direction_rad : float
        beta [rad], the lab direction the state should expand along (lab x or y, 0 or pi/2 mod
        pi, for the coherence objective or a purity floor).
    perp_weight, axial_weight : float
        w_perp, w_z (dimensionless).
    linear_fraction : float
        f, radius of the linear region in units of the peak separation.
    escape_probability_max : float
        p_max.
    quantity : {"spread", "coherence"}
        What is maximised along beta.
    purity_floor : float
        Least purity Tr rho^2 of the three-axis state at T (0: no constraint).
    """

    direction_rad: float = 0.0
    perp_weight: float = 1.0
    axial_weight: float = 0.5
    linear_fraction: float = 0.1
    escape_probability_max: float = 0.01
    quantity: str = "spread"
    purity_floor: float = 0.0

    def __post_init__(self):
        if self.quantity not in QUANTITIES:
            raise ConfigError(f"objective.quantity: got {self.quantity!r}, expected one of "
                              f"{', '.join(QUANTITIES)}")
        if not 0.0 <= self.purity_floor < 1.0:
            raise ConfigError(f"objective.purity_floor: got {self.purity_floor!r}, expected within [0, 1)")
        if self.quantum and self.lab_axis is None:
            raise ConfigError(f"objective.direction_rad: got {self.direction_rad!r}, expected lab x or y "
                              "(0 or pi/2 mod pi) for the coherence objective or a purity floor")

    @property
    def quantum(self) -> bool:
        """True when J or a constraint needs the coherence states (determinants, purity)."""
        return self.quantity == "coherence" or self.purity_floor > 0.0

    @property
    def lab_axis(self) -> int | None:
        """0 (x) or 1 (y) when beta lies along a lab axis (mod pi, within 1e-12 rad), else None."""
        for axis in (0, 1):
            if abs(math.remainder(self.direction_rad - axis * math.pi / 2, math.pi)) <= 1e-12:
                return axis
        return None


def peak_separation_m(model) -> float:
    """Distance [m] between the two bright peaks (on the inverted axis), 2 x'_peak."""
    return 2.0 * model.peak_positions()[0]


def directional_variances(p, beta: float):
    """(var along beta, var across beta, var z) [m^2] of a lab covariance (numpy or CasADi)."""
    c, s = math.cos(beta), math.sin(beta)
    along = c * c * p[0, 0] + 2 * c * s * p[0, 1] + s * s * p[1, 1]
    across = s * s * p[0, 0] - 2 * c * s * p[0, 1] + c * c * p[1, 1]
    return along, across, p[2, 2]


def objective_value(objective: ExpansionObjective, covariance0, covariance_T, *,
                    det_ratio=None, xp=np):
    """J of a final covariance (numpy or CasADi ``xp``; see :class:`ExpansionObjective`).

    ``det_ratio`` is det C_beta(T) / det C_beta(0) of the (x_beta, v_beta) block, needed by the
    coherence objective (propagated without cancellation:
    :func:`~saddlectl.protocols.coherence.propagate_coherence` or
    :class:`~saddlectl.protocols.optimal.CovarianceIntegrator`).
    """
    v0 = directional_variances(covariance0, objective.direction_rad)
    vt = directional_variances(covariance_T, objective.direction_rad)
    lead = -xp.log(vt[0] / v0[0])
    if objective.quantity == "coherence":  # ln xi = ln s_beta - ln det C_beta / 2 + const
        if det_ratio is None:
            raise ConfigError("objective_value: the coherence objective needs det_ratio")
        lead = lead + xp.log(det_ratio)
    return 0.5 * (lead + objective.perp_weight * xp.log(vt[1] / v0[1])
                  + objective.axial_weight * xp.log(vt[2] / v0[2]))


@dataclass(frozen=True)
class ExpansionMetrics(MappingResult):
    """The terms of the expansion objective for a predicted final covariance (lab frame).

    Attributes
    ----------
    objective_J : float
        The objective (dimensionless; smaller is better).
    expansion_factor, perp_spread_factor, axial_spread_factor : float
        Final / initial standard deviation along the chosen direction, across it, and along z.
    escape_probability : float
        Probability that the transverse displacement exceeds ``linear_radius_m``.
    linear_radius_m : float
        Radius [m] within which the potential is treated as quadratic.
    final_orientation_rad, orientation_error_rad : float
        Lab angle [rad] of the inverted axis at the end, and its distance to the direction (mod pi).
    std_along_m, std_across_m : float
        Final standard deviations [m] along and across the direction.
    coherence_gain, purity_final : float, optional
        xi_beta(T) / xi_beta(0) and the purity of the three-axis state at T (present when the
        objective needs them, :attr:`ExpansionObjective.quantum`).
    """

    objective_J: float
    expansion_factor: float
    perp_spread_factor: float
    axial_spread_factor: float
    escape_probability: float
    linear_radius_m: float
    final_orientation_rad: float
    orientation_error_rad: float
    std_along_m: float
    std_across_m: float
    coherence_gain: float | None = None
    purity_final: float | None = None


def expansion_metrics(lgm: LinearGaussianModel, objective: ExpansionObjective,
                      covariance0: np.ndarray, covariance_T: np.ndarray,
                      final_theta_rad: float, *, coherence=None) -> ExpansionMetrics:
    """The objective's terms for a predicted final covariance (see :class:`ExpansionObjective`).

    ``coherence`` is the :class:`~saddlectl.protocols.coherence.CoherencePropagation` from 0 to T
    (first and last times), needed when the objective is quantum (:attr:`ExpansionObjective.quantum`).
    """
    if objective.quantum and coherence is None:
        raise ConfigError("expansion_metrics: the coherence objective and the purity floor need the "
                          "propagated coherence")
    beta = objective.direction_rad
    v0 = directional_variances(covariance0, beta)
    vt = directional_variances(covariance_T, beta)
    radius = objective.linear_fraction * peak_separation_m(lgm.model)
    p_esc = float(transverse_escape_probability(covariance_T[0, 0], covariance_T[0, 1],
                                                covariance_T[1, 1], radius))
    phi = lgm.inverted_axis_angle(final_theta_rad)
    misalign = math.remainder(phi - beta, math.pi)
    factors = [math.sqrt(b / a) for a, b in zip(v0, vt, strict=True)]
    quantum = {}
    if coherence is not None and objective.lab_axis is not None:
        k = objective.lab_axis
        xi = coherence.coherence_length_m()[:, k]
        dets = coherence.marginal_determinants[:, k]
        quantum = {"coherence_gain": float(xi[-1] / xi[0]),
                   "purity_final": float(coherence.purity()[-1]), "det_ratio": dets[-1] / dets[0]}
    j = float(objective_value(objective, covariance0, covariance_T,
                              det_ratio=quantum.pop("det_ratio", None)))
    return ExpansionMetrics(objective_J=j, expansion_factor=factors[0], perp_spread_factor=factors[1],
                            axial_spread_factor=factors[2], escape_probability=p_esc,
                            linear_radius_m=radius, final_orientation_rad=phi,
                            orientation_error_rad=misalign, std_along_m=math.sqrt(vt[0]),
                            std_across_m=math.sqrt(vt[1]), **quantum)


def predicted_metrics(lgm: LinearGaussianModel, objective: ExpansionObjective, protocol,
                      covariance0: np.ndarray, *, rtol: float = 1e-10) -> ExpansionMetrics:
    """:func:`expansion_metrics` of a protocol's predicted covariance at its end T.

    With a quantum objective the state is propagated with its determinants
    (:func:`~saddlectl.protocols.coherence.protocol_coherence`), else by
    :meth:`LinearGaussianModel.propagate`.
    """
    times = [0.0, protocol.duration_s]
    if objective.quantum:
        coherence = protocol_coherence(lgm, protocol, times, covariance0, rtol=rtol)
        return expansion_metrics(lgm, objective, covariance0, coherence.covariances[-1],
                                 protocol.final_theta_rad, coherence=coherence)
    _, covs = lgm.propagate(protocol, times, covariance0, rtol=rtol)
    return expansion_metrics(lgm, objective, covariance0, covs[-1], protocol.final_theta_rad)
