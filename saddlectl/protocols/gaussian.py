"""Linear-Gaussian prediction of a rotation protocol in the lab frame: its initial states and objectives.

The model and its propagation (the lab-frame Jacobian J(theta), the force noise Q, the moments
integrated on the exact theta(t) of the protocol's drive) are
:class:`saddlectl.linear.gaussian.LinearGaussianModel`. Here: the states a protocol starts from
(:func:`initial_covariance`), and the objectives (:func:`expansion_metrics`): the position spread
along a lab direction beta at T and across it, the axial spread, the probability that the
transverse radius exceeds a stated fraction of the peak separation (exact for a 2-D Gaussian,
:func:`transverse_escape_probability`) and the orientation of the inverted axis once the rotation
has stopped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.constants as sc

from saddlectl.control.lqg import design_lti_lqg, rotation_averaged
from saddlectl.errors import ConfigError
from saddlectl.frames import frame_transform
from saddlectl.linalg.lyapunov import stationary_covariance
from saddlectl.linear.gaussian import LinearGaussianModel
from saddlectl.protocols.coherence import protocol_coherence
from saddlectl.quantum.gaussian_states import ground_state
from saddlectl.quantum.normal_modes import normal_modes
from saddlectl.results import MappingResult

#: angular quadrature points of the escape probability (periodic trapezoid rule: converges
#: geometrically; 64 points give 1e-12 for axis ratios up to ~100)
ESCAPE_QUADRATURE = 64


# ---------------------------------------------------------------------- initial states
def initial_covariance(lgm: LinearGaussianModel, omega_rad_s: float, *, theta_rad: float = 0.0,
                       kind: str = "lqg", temperature_K: float | None = None,
                       input_weight: float = 100.0) -> np.ndarray:
    """Lab-frame covariance (6 x 6) [m^2, m^2/s, m^2/s^2] of the state the protocol starts from.

    Parameters
    ----------
    lgm : LinearGaussianModel
        The lab-frame linear-Gaussian model of the setup.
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
        kt_m = sc.k * lgm.model.temperature_K / lgm.mass_kg
        sigma = np.sqrt(kt_m) / lgm.model.gaussian_tweezer_frequencies_rad_s
        return np.diag(np.concatenate([sigma**2, [kt_m] * 3]))
    if kind == "ground":
        modes = normal_modes(lgm.model, omega_rad_s)
        return ground_state(modes, theta_rad=theta_rad).state_covariance(frame="lab")
    if kind == "lqg":
        design = design_lti_lqg(lgm.model, omega_rad_s, input_weight=input_weight)
        p_rot = design.closed_loop_covariance()[:6, :6]
    elif kind == "thermal":
        if temperature_K is None or temperature_K <= 0:
            raise ConfigError(f"initial.temperature_K: got {temperature_K!r}, expected a "
                              "positive temperature for kind 'thermal'")
        a, b = lgm.model.rotating_frame_matrices(omega_rad_s)
        w = b @ np.diag(rotation_averaged(lgm.model.gas_force_psd_two_sided)) @ b.T
        p_rot = stationary_covariance(a, w) * temperature_K / lgm.model.temperature_K
    else:
        raise ConfigError(f"initial.kind: got {kind!r}, expected lqg, thermal, tweezer or ground")
    t = frame_transform(theta_rad, omega_rad_s)
    return t @ p_rot @ t.T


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
    _, covs = lgm.propagate(protocol.drive, times, covariance0, rtol=rtol)
    return expansion_metrics(lgm, objective, covariance0, covs[-1], protocol.final_theta_rad)
