"""Sampled-data LQG in the lab frame: what an FPGA running at a fixed sample rate executes.

The plant is the exact zero-order-hold discretization of the lab-frame linear plant at constant
Omega, :func:`saddlectl.linear.sampled.discretize_lab_plant` (N-periodic when the half-turn
pi/Omega is N samples); the estimator is the discrete Kalman filter of
:mod:`saddlectl.control.kalman`; closed-loop covariances and energies come from
:mod:`saddlectl.control.closed_loop`.

Designs
-------
* :func:`design_periodic_lqg`: periodic discrete LQG (N gain pairs) from :func:`periodic_dare`.
* :func:`design_finite_horizon_lqg`: long backward / forward Riccati recursions for an
  incommensurate rate, with the residual stated (two-sided sandwich of the terminal/initial
  conditions).
* :func:`design_sampled_lti_lqg`, :func:`best_lti_lqg`: time-invariant sampled designs in the
  rotating frame (the "LTI" reference), expressed in the lab frame in the same form, so that the
  same controller and closed-loop covariance code evaluate them on the true periodic plant. With
  anisotropic detection the rotating-frame noise R^T V R turns with the frame; an LTI design must
  assume a rotation-invariant (isotropic in x'y') noise, and "best LTI" is the one whose assumed
  transverse noise minimises the true closed-loop energy (it lands at the rotation average
  (V_x + V_y)/2 to within 2 % in v and 1e-5 in energy for ``models/paper_feedback.yaml``).
* :class:`~saddlectl.control.sampled_controller.PeriodicLqgController` runs a design as the
  simulator's controller (:mod:`saddlectl.control.sampled_controller`).

Controller forms (``delay_samples``)
------------------------------------
0 (filter / current-estimator form, default): at t_k the FPGA reads y_k and immediately applies

    xhat_{k|k} = xhat_{k|k-1} + M_k (y_k - C xhat_{k|k-1}),   u_k = -K_k xhat_{k|k},
    xhat_{k+1|k} = A_d[k] xhat_{k|k} + B_d[k] u_k.

1 (predictor form, one sample of computation delay, ``simulate(..., delay_samples=1)``): the
command computed from y_k is applied from t_{k+1} on,

    xhat_{k+1|k} = A_d[k] xhat_{k|k-1} + B_d[k] u_k + L_k (y_k - C xhat_{k|k-1}),
    u_{k+1} = -K_{k+1} xhat_{k+1|k},     L_k = A_d[k] M_k.

Both are LQG optimal for their information pattern (separation principle); K_k, M_k, L_k are the
same in both forms. d >= 2 samples of latency: :mod:`saddlectl.control.delay` (the plant augmented
with a shift register of the d pending forces; the same K_k, M_k with a d-step prediction).

Cost
----
J = sum_k h (x_k' Q_k x_k + u_k' R u_k) with Q_k = T(theta_k)^-T Q' T(theta_k)^-1, Q' the
rotating-frame weight of :func:`saddlectl.control.lqg.energy_weights` (joules per squared state
unit), R [J/N^2] acting on the lab force (default I / (m Omega^2) as in
:func:`saddlectl.control.lqg.design_lti_lqg`), i.e. the rectangle rule of the continuous cost
of the LTI design.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
from scipy import linalg, optimize

from saddlectl.control.closed_loop import (
    ClosedLoopEnergy,
    closed_loop_covariance,
    closed_loop_energy,
    closed_loop_maps,
)
from saddlectl.control.delay import delay_design
from saddlectl.control.kalman import kalman_recursion, stationary_kalman
from saddlectl.control.lqg import energy_weights
from saddlectl.control.riccati import periodic_dare
from saddlectl.errors import ConfigError, SolverError, SolverStatus
from saddlectl.frames import frame_transform, inverse_frame_transform, rotation
from saddlectl.linalg.gaussian_samples import gaussian_samples
from saddlectl.linalg.scaling import state_scale
from saddlectl.linalg.symmetric import symmetrize
from saddlectl.linear.sampled import (
    COMMENSURATE_RTOL,
    SampledLabPlant,
    check_sampled_design,
    commensurate_period,
    commensurate_sample_rates,
    discretize_lab_plant,
)

__all__ = [
    "InitialStates",
    "SampledLqgDesign",
    "best_lti_lqg",
    "design_finite_horizon_lqg",
    "design_periodic_lqg",
    "design_sampled_lti_lqg",
]


# ------------------------------------------------------------------------------------------------
# design results
# ------------------------------------------------------------------------------------------------


class InitialStates(NamedTuple):
    """Result of :meth:`SampledLqgDesign.stationary_initial_states` (unpacks as a pair).

    Attributes
    ----------
    states : ndarray (n_particles, 6)
        Absolute lab states [m, m/s] (for ``simulate(initial=...)``).
    estimates : ndarray (n_particles, 6)
        A priori estimates xhat_{0|-1} relative to the equilibrium [m, m/s] (for
        ``PeriodicLqgController(initial_estimate=...)``).
    """

    states: np.ndarray
    estimates: np.ndarray


@dataclass(frozen=True, eq=False)
class SampledLqgDesign:
    """A sampled-data LQG controller in the lab frame (periodic, finite-horizon or LTI-derived).

    Sample k uses index ``k mod N`` (periodic designs) or ``k`` (finite horizon, k < n).

    Attributes
    ----------
    kind : {"periodic", "finite-horizon", "lti"}
    plant : SampledLabPlant
        The sampled plant over the stored samples (N for periodic / LTI designs).
    K : ndarray (n, 3, 6)
        State-feedback gains, u_k = -K_k xhat [N/m, N s/m] (lab force from the lab state).
    M : ndarray (n, 6, 3)
        Measurement-update gains [1, 1/s] (filter form).
    L : ndarray (n, 6, 3)
        Predictor gains L_k = A_d[k] M_k [1, 1/s].
    X : ndarray (n, 6, 6)
        Control Riccati solutions (cost units J s per squared state unit).
    P : ndarray (n, 6, 6)
        A priori error covariances Cov(x_k - xhat_{k|k-1}) assumed by the filter [m^2, ...]
        (for the LTI design: those of its own rotation-averaged model).
    Q, R : ndarray
        Per-sample state weights Q_k h (n, 6, 6) and input weight R h (3, 3) of the discrete cost.
    delay_samples : int
        0 (filter form) or 1 (predictor form), see the module docstring.
    covariance : ndarray (n, 12, 12)
        Predicted closed-loop covariance of [x_k; e_k] at the sample instants, e_k = x_k -
        xhat_{k|k-1} (stationary periodic for periodic / LTI designs).
    closed_loop_multipliers : ndarray of complex (12,)
        Eigenvalues of the closed-loop monodromy over N samples (periodic / LTI designs; empty for
        finite horizon), sorted by decreasing modulus.
    control_multipliers, filter_multipliers : ndarray of complex (6,)
        Those of the control (A - B K) and filter (A - L C) products from :func:`periodic_dare`
        (periodic), from the LTI solution (LTI) or empty.
    info : dict
        Diagnostics (Riccati residuals, convergence figures, scalings, the assumed noise).
    """

    kind: str
    plant: SampledLabPlant
    K: np.ndarray
    M: np.ndarray
    L: np.ndarray
    X: np.ndarray
    P: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    delay_samples: int
    covariance: np.ndarray
    closed_loop_multipliers: np.ndarray
    control_multipliers: np.ndarray
    filter_multipliers: np.ndarray
    info: dict = field(default_factory=dict, repr=False)

    @property
    def n_gains(self) -> int:
        """Number of stored gain pairs."""
        return int(self.K.shape[0])

    @property
    def periodic(self) -> bool:
        """True if the gains repeat with period :attr:`n_gains`."""
        return self.kind in ("periodic", "lti")

    @property
    def state_covariance(self) -> np.ndarray:
        """Predicted (n, 6, 6) covariance of the lab state x_k at the sample instants."""
        return self.covariance[:, :6, :6]

    def energy(self, model) -> ClosedLoopEnergy:
        """:func:`~saddlectl.control.closed_loop.closed_loop_energy` of the predicted covariance."""
        return closed_loop_energy(model, self.plant, self.state_covariance)

    def stationary_initial_states(self, rng: np.random.Generator, n_particles: int
                                  ) -> InitialStates:
        """Draw states and estimates from the predicted closed-loop distribution at sample 0.

        Parameters
        ----------
        rng : numpy.random.Generator
        n_particles : int

        Returns
        -------
        InitialStates
        """
        z = gaussian_samples(self.covariance[0], n_particles, seed=rng)
        x, e = z[:, :6], z[:, 6:]
        states = x.copy()
        states[:, :3] += self.plant.equilibrium_m
        return InitialStates(states=states, estimates=x - e)


# ------------------------------------------------------------------------------------------------
# weights and scalings
# ------------------------------------------------------------------------------------------------


def _default_weights(model, omega, Q, R):
    q = energy_weights(model, omega) if Q is None else np.asarray(Q, float)
    if q.shape != (6, 6):
        raise ConfigError(f"Q: expected a (6, 6) rotating-frame state weight, got shape {q.shape}")
    r = np.eye(3) / (model.mass_kg * omega**2) if R is None else np.asarray(R, float)
    if r.shape != (3, 3):
        raise ConfigError(f"R: expected a (3, 3) input weight [J/N^2], got shape {r.shape}")
    return q, r


def _lab_weights(q_rot, plant_thetas, omega, h):
    t_inv = inverse_frame_transform(plant_thetas, omega)
    return symmetrize(np.swapaxes(t_inv, 1, 2) @ q_rot @ t_inv) * h


def _longer_delay(delay_samples) -> bool:
    """True for an integer latency of 2 samples or more (designed by :func:`delay_design`)."""
    return (isinstance(delay_samples, int | np.integer) and not isinstance(delay_samples, bool)
            and delay_samples >= 2)


# ------------------------------------------------------------------------------------------------
# periodic design
# ------------------------------------------------------------------------------------------------


def _scaled_problem(plant, q_d, r_d):
    units = plant.scales()
    d, u0, ell = units.state, units.force_N, units.length_m
    di = 1.0 / d
    a_s = plant.A_d * di[None, :, None] * d[None, None, :]
    b_s = plant.B_d * di[None, :, None] * u0
    q_s = q_d * d[None, :, None] * d[None, None, :]
    cost = float(np.linalg.norm(q_s.mean(axis=0), 2))
    r_s = r_d * u0**2
    c_s = plant.C_d * d[None, :] / ell
    w_s = plant.W_d * di[None, :, None] * di[None, None, :]
    v_s = plant.V_d / ell**2
    return dict(d=d, u0=u0, ell=ell, cost=cost, a=a_s, b=b_s, q=q_s / cost, r=r_s / cost, c=c_s,
                w=w_s, v=v_s)


def design_periodic_lqg(model, omega_rad_s: float, sample_rate_hz: float, *, Q=None, R=None,
                        delay_samples: int = 0, theta0_rad: float = 0.0) -> SampledLqgDesign:
    """Periodic discrete LQG of the sampled lab-frame plant (N gain pairs per half-turn).

    Parameters
    ----------
    model : TrapModel
        Setup with a ``detection`` section (any eta_x, eta_y, eta_z).
    omega_rad_s : float
        Rotation rate [rad/s].
    sample_rate_hz : float
        fs [Hz]; pi fs / Omega must be an integer N within :data:`COMMENSURATE_RTOL`.
    Q : ndarray (6, 6), optional
        Rotating-frame state weight [J/m^2, J s^2/m^2]; default
        :func:`saddlectl.control.lqg.energy_weights`. Applied in the lab as
        Q_k = T(theta_k)^-T Q T(theta_k)^-1.
    R : ndarray (3, 3), optional
        Weight of the lab force [J/N^2]; default I / (m Omega^2) (as the LTI design). For
        ``models/paper_feedback.yaml`` at 1.49 Omega_c, fs = 10 MHz this gives control Floquet
        rates 4e5-2.5e6 /s and estimation rates 2.3e4-7e4 /s (eta_y = 0.1 %; 3.8e4-7e4 /s with the
        setup's 1 %), i.e. energy cooling rates of a few 1e4 /s as with the LTI design.
    delay_samples : int
        Loop latency [samples]: 0 (filter form) or 1 (predictor form), the controller form used for
        the predicted covariance (module docstring); 2 or more: the design for that latency,
        :func:`saddlectl.control.delay.delay_design` of the delay-0 design (a
        :class:`~saddlectl.control.delay.DelayedLqgDesign`, also usable for 0 and 1).
    theta0_rad : float
        Saddle angle at t = 0 [rad].

    Returns
    -------
    SampledLqgDesign or DelayedLqgDesign
        ``kind="periodic"`` (a DelayedLqgDesign for ``delay_samples >= 2``).
        ``control_multipliers`` and ``filter_multipliers`` come from
        :func:`periodic_dare`, ``closed_loop_multipliers`` independently from the monodromy of
        the 12-dimensional closed loop; ``info`` has the Riccati residuals.

    Raises
    ------
    ConfigError
        Arguments refused by :func:`~saddlectl.linear.sampled.check_sampled_design`, or
        pi fs / Omega is not an integer (the message gives the nearest compatible rates; use
        :func:`design_finite_horizon_lqg` otherwise).
    """
    if _longer_delay(delay_samples):
        return delay_design(design_periodic_lqg(model, omega_rad_s, sample_rate_hz, Q=Q, R=R,
                                                theta0_rad=theta0_rad), delay_samples=delay_samples)
    omega_rad_s, sample_rate_hz, theta0_rad = check_sampled_design(omega_rad_s, sample_rate_hz, theta0_rad,
                                                                   delay_samples)
    period = commensurate_period(omega_rad_s, sample_rate_hz)
    if period is None:
        ratio = math.pi * float(sample_rate_hz) / float(omega_rad_s)
        near = ", ".join(f"{f / 1e6:.9g} MHz" for f in commensurate_sample_rates(
            omega_rad_s, sample_rate_hz))
        raise ConfigError(
            f"sample_rate_hz: the half-turn pi/Omega is {ratio:.9g} samples at "
            f"{sample_rate_hz:.9g} Hz, not an integer (relative tolerance {COMMENSURATE_RTOL:g}), so "
            f"the sampled plant is not periodic; use a compatible rate ({near}) or "
            "design_finite_horizon_lqg")
    plant = discretize_lab_plant(model, omega_rad_s, sample_rate_hz, theta0_rad=theta0_rad)
    q_rot, r = _default_weights(model, float(omega_rad_s), Q, R)
    h = plant.sample_period_s
    q_d = _lab_weights(q_rot, plant.thetas_rad, plant.omega_rad_s, h)
    r_d = r * h
    sp = _scaled_problem(plant, q_d, r_d)
    ctrl = periodic_dare(list(sp["a"]), list(sp["b"]), list(sp["q"]), sp["r"], kind="control")
    filt = periodic_dare(list(sp["a"]), sp["c"], list(sp["w"]), sp["v"], kind="filter")
    d, u0, ell, cost = sp["d"], sp["u0"], sp["ell"], sp["cost"]
    k_g = np.array(ctrl.K_grid) * u0 / d[None, None, :]
    x_r = np.array(ctrl.X_grid) * cost / np.outer(d, d)[None]
    m_g = np.array(filt.M_grid) * d[None, :, None] / ell
    l_g = np.array(filt.L_grid) * d[None, :, None] / ell
    p_r = np.array(filt.X_grid) * np.outer(d, d)[None]
    cl = closed_loop_covariance(plant, k_g, m_g, delay_samples=delay_samples)
    info = {"control_residual": ctrl.residual, "filter_residual": filt.residual,
            "covariance_wrap_residual": cl.wrap_residual, "length_scale_m": ell,
            "force_scale_N": u0, "cost_scale": cost, "period_samples": period}
    return SampledLqgDesign(
        kind="periodic", plant=plant, K=k_g, M=m_g, L=l_g, X=x_r, P=p_r, Q=q_d, R=r_d,
        delay_samples=int(delay_samples), covariance=cl.covariance,
        closed_loop_multipliers=cl.multipliers,
        control_multipliers=np.asarray(ctrl.closed_loop_multipliers),
        filter_multipliers=np.asarray(filt.closed_loop_multipliers), info=info)


# ------------------------------------------------------------------------------------------------
# LTI designs in the rotating frame, expressed in the lab
# ------------------------------------------------------------------------------------------------


def _nondimensional_dare(a, b, q, r, d, u0):
    """Stabilising X of the control DARE in units x = diag(d) x~, u = u0 u~ (X = D^-1 X~ D^-1)."""
    di = 1.0 / d
    a_s = a * di[:, None] * d[None, :]
    b_s = b * di[:, None] * u0
    q_s = q * np.outer(d, d)
    cost = float(np.linalg.norm(q_s, 2))
    x_s = linalg.solve_discrete_are(a_s, b_s, q_s / cost, r * u0**2 / cost)
    return cost * x_s / np.outer(d, d)


def _rotating_lti(plant: SampledLabPlant, q_rot, r, v_rot):
    """Discrete LTI LQG in the rotating frame: x'_{k+1} = Phi x' + Gamma u' + w', y' = [I 0] x' + v'.

    Returns K' (u' = -K' xhat'), M' (filter gain), P' (a priori covariance), X', Phi', Gamma', C.
    The noise W' is the rotation average of the true one
    (:class:`~saddlectl.linear.sampled.RotatingFrameSampler`).
    """
    sampler = plant.rotating
    if sampler is None:
        raise ConfigError("laser.polarization: an LTI rotating-frame design needs a focus that rotates "
                          "rigidly (paraxial, or circular polarisation); this one changes shape as it "
                          "turns: use design_periodic_lqg")
    phi, gam = sampler.transition, sampler.input_response
    h = plant.sample_period_s
    units = plant.scales()
    d, ell = units.state, units.length_m
    x = _nondimensional_dare(phi, gam, q_rot * h, r * h, d, units.force_N)
    k = np.linalg.solve(r * h + gam.T @ x @ gam, gam.T @ x @ phi)
    c = plant.C_d  # [I 0]: y' = R^T y measures the rotating-frame position
    filt = stationary_kalman(phi, c, sampler.averaged_noise_covariance(), v_rot, state_scale=d,
                             output_scale=ell)
    return k, filt.gain, filt.covariance, x, phi, gam, c


def _monodromy_eigvals(mats: np.ndarray, omega: float) -> np.ndarray:
    """Eigenvalues of mats[n-1] ... mats[0] (lab 6 x 6, taken in Omega-scaled velocity units)."""
    d = state_scale(1.0, omega)
    phi = np.eye(mats.shape[1])
    for m in mats * (1.0 / d)[None, :, None] * d[None, None, :]:
        phi = m @ phi
    ev = np.linalg.eigvals(phi)
    return ev[np.argsort(-np.abs(ev))]


def _lti_to_lab(plant, k_rot, m_rot):
    """Lab gains of a rotating-frame LTI controller: K_k = R_k K' T_k^-1, M_k = T_k M' R_k^T."""
    rk = rotation(plant.thetas_rad)
    t_inv = inverse_frame_transform(plant.thetas_rad, plant.omega_rad_s)
    t = frame_transform(plant.thetas_rad, plant.omega_rad_s)
    return rk @ k_rot @ t_inv, t @ m_rot @ np.swapaxes(rk, 1, 2)


def design_sampled_lti_lqg(model, omega_rad_s: float, sample_rate_hz: float, *, Q=None, R=None,
                           assumed_noise_m2=None, delay_samples: int = 0,
                           theta0_rad: float = 0.0) -> SampledLqgDesign:
    """Time-invariant sampled LQG in the rotating frame, evaluated on the true periodic plant.

    The rotating-frame sampled model x'_{k+1} = Phi' x'_k + Gamma' u'_k + w'_k,
    y'_k = R(theta_k)^T y_k = [I 0] x'_k + v'_k (u'_k = R(theta_k)^T u_k) is exact and time
    invariant except for the noise covariances R^T V R and W'(theta_k). The LTI design replaces
    them by constants: W' by its rotation average and V' by ``assumed_noise_m2`` (default the
    rotation average, diag((V_x + V_y)/2, (V_x + V_y)/2, V_z)), solves the two DAREs (scipy, in
    scaled units) and runs in the lab as K_k = R_k K' T_k^-1, M_k = T_k M' R_k^T. Its closed-loop
    covariance is that of these gains on the true plant (:func:`closed_loop_covariance`).

    Parameters
    ----------
    assumed_noise_m2 : ndarray (3, 3) or (3,), optional
        Measurement-noise covariance per sample [m^2] assumed in the rotating frame.
    Other parameters
        As :func:`design_periodic_lqg` (the same commensurability requirement, so that the
        evaluation is periodic).

    Returns
    -------
    SampledLqgDesign or DelayedLqgDesign
        ``kind="lti"`` (a DelayedLqgDesign for ``delay_samples >= 2``, module docstring); ``P``
        holds the a priori covariances of the design's own (averaged) model,
        transformed to the lab.
    """
    if _longer_delay(delay_samples):
        return delay_design(design_sampled_lti_lqg(model, omega_rad_s, sample_rate_hz, Q=Q, R=R,
                                                   assumed_noise_m2=assumed_noise_m2,
                                                   theta0_rad=theta0_rad), delay_samples=delay_samples)
    omega_rad_s, sample_rate_hz, theta0_rad = check_sampled_design(omega_rad_s, sample_rate_hz, theta0_rad,
                                                                   delay_samples)
    if commensurate_period(omega_rad_s, sample_rate_hz) is None:
        raise ConfigError("sample_rate_hz: pi fs / Omega must be an integer to evaluate the LTI "
                          f"design periodically; nearest compatible rates: "
                          f"{commensurate_sample_rates(omega_rad_s, sample_rate_hz)} Hz")
    plant = discretize_lab_plant(model, omega_rad_s, sample_rate_hz, theta0_rad=theta0_rad)
    q_rot, r = _default_weights(model, float(omega_rad_s), Q, R)
    return _lti_design(plant, q_rot, r, assumed_noise_m2, delay_samples)


def _lti_design(plant: SampledLabPlant, q_rot, r, assumed_noise_m2, delay_samples):
    v = np.diag(plant.V_d)
    if assumed_noise_m2 is None:
        v_rot = np.diag([(v[0] + v[1]) / 2, (v[0] + v[1]) / 2, v[2]])
    else:
        v_rot = np.asarray(assumed_noise_m2, float)
        v_rot = np.diag(v_rot) if v_rot.ndim == 1 else v_rot
    k_rot, m_rot, p_rot, x_rot = _rotating_lti(plant, q_rot, r, v_rot)[:4]
    k_g, m_g = _lti_to_lab(plant, k_rot, m_rot)
    l_g = plant.A_d @ m_g
    t = frame_transform(plant.thetas_rad, plant.omega_rad_s)
    t_inv = inverse_frame_transform(plant.thetas_rad, plant.omega_rad_s)
    h = plant.sample_period_s
    cl = closed_loop_covariance(plant, k_g, m_g, delay_samples=delay_samples)
    ctrl_mult = _monodromy_eigvals(plant.A_d - plant.B_d @ k_g, plant.omega_rad_s)
    filt_mult = _monodromy_eigvals(plant.A_d - l_g @ plant.C_d, plant.omega_rad_s)
    return SampledLqgDesign(
        kind="lti", plant=plant, K=k_g, M=m_g, L=l_g,
        X=np.swapaxes(t_inv, 1, 2) @ x_rot @ t_inv, P=t @ p_rot @ np.swapaxes(t, 1, 2),
        Q=_lab_weights(q_rot, plant.thetas_rad, plant.omega_rad_s, h), R=r * h,
        delay_samples=int(delay_samples), covariance=cl.covariance,
        closed_loop_multipliers=cl.multipliers,
        control_multipliers=ctrl_mult, filter_multipliers=filt_mult,
        info={"assumed_noise_m2": v_rot, "K_rot": k_rot, "M_rot": m_rot, "P_rot": p_rot,
              "X_rot": x_rot, "covariance_wrap_residual": cl.wrap_residual,
              "period_samples": plant.n_samples})


def best_lti_lqg(model, omega_rad_s: float, sample_rate_hz: float, *, Q=None, R=None,
                 delay_samples: int = 0, theta0_rad: float = 0.0, xatol: float = 1e-3
                 ) -> SampledLqgDesign:
    """The best LTI rotating-frame design in the sense used for the periodic-vs-LTI comparison.

    "Best LTI" = the :func:`design_sampled_lti_lqg` whose assumed transverse measurement noise
    v (isotropic, diag(v, v, V_z): the only rotation-invariant choices, so the design stays time
    invariant in the rotating frame) minimises the *predicted true* total closed-loop energy
    (:func:`~saddlectl.control.closed_loop.closed_loop_energy`, on the periodic plant), v
    searched on a log scale over [min(V_x, V_y) / 4, 4 max(V_x, V_y)] (bounded Brent, tolerance
    ``xatol`` in ln v). This
    includes the rotation-averaged noise (the default of :func:`design_sampled_lti_lqg`) and any
    other isotropisation (e.g. the harmonic mean). ``info["v_search"]`` gives the optimum and the
    energies of the averaged and harmonic-mean choices.
    """
    base = design_sampled_lti_lqg(model, omega_rad_s, sample_rate_hz, Q=Q, R=R,
                                  delay_samples=delay_samples, theta0_rad=theta0_rad)
    plant = base.plant
    q_rot, r = _default_weights(model, float(omega_rad_s), Q, R)
    vx, vy, vz = np.diag(plant.V_d)

    def design(lnv):
        return _lti_design(plant, q_rot, r, [math.exp(lnv), math.exp(lnv), vz], delay_samples)

    def total(lnv):
        return design(lnv).energy(model).total_energy_J

    lo, hi = math.log(min(vx, vy) / 4), math.log(4 * max(vx, vy))
    res = optimize.minimize_scalar(total, bounds=(lo, hi), method="bounded",
                                   options={"xatol": xatol})
    best = design(float(res.x))
    e_avg = total(math.log((vx + vy) / 2))
    e_harm = total(math.log(2 / (1 / vx + 1 / vy)))
    if min(e_avg, e_harm) < res.fun:  # the bounded search is local: keep the best seen
        lnv = math.log((vx + vy) / 2) if e_avg <= e_harm else math.log(2 / (1 / vx + 1 / vy))
        best = design(lnv)
    info = dict(best.info)
    info["v_search"] = {"v_best_m2": float(best.info["assumed_noise_m2"][0, 0]),
                        "energy_best_J": best.energy(model).total_energy_J,
                        "energy_averaged_J": e_avg, "energy_harmonic_J": e_harm,
                        "v_averaged_m2": (vx + vy) / 2, "v_harmonic_m2": 2 / (1 / vx + 1 / vy),
                        "bounds_m2": (math.exp(lo), math.exp(hi))}
    return replace(best, info=info)


# ------------------------------------------------------------------------------------------------
# finite-horizon design
# ------------------------------------------------------------------------------------------------


def _riccati_backward(a, b, q, r, x_end):
    """Backward control recursions over the (scaled) sequences from a batch of terminal values
    x_end (j, 6, 6); returns K (j, n, m, 6) and X (j, n, 6, 6) (X_k, K_k for k = 0 .. n-1)."""
    n, nb = a.shape[0], x_end.shape[0]
    ks = np.empty((nb, n, b.shape[2], a.shape[1]))
    xs = np.empty((nb, n, a.shape[1], a.shape[1]))
    x = x_end
    for k in range(n - 1, -1, -1):
        ak, bk = a[k], b[k]
        bx = bk.T @ x  # (j, m, 6)
        kk = np.linalg.solve(r + bx @ bk, bx @ ak)
        x = q[k] + ak.T @ x @ ak - (ak.T @ np.swapaxes(bx, 1, 2)) @ kk
        x = 0.5 * (x + np.swapaxes(x, 1, 2))
        ks[:, k], xs[:, k] = kk, x
    return ks, xs


def _rel_gain_diff(g1, g2):
    num = np.linalg.norm(g1 - g2, axis=(1, 2))
    return num / np.maximum(np.linalg.norm(g1, axis=(1, 2)), 1e-300)


def design_finite_horizon_lqg(model, omega_rad_s: float, sample_rate_hz: float, n_steps: int, *,
                              Q=None, R=None, delay_samples: int = 0, theta0_rad: float = 0.0,
                              tol: float = 1e-12, max_burn_in: int = 2_000_000
                              ) -> SampledLqgDesign:
    """Time-varying sampled LQG over a long horizon, for any (also incommensurate) rate.

    The gains for samples k = 0 .. n_steps-1 are those of the stationary time-varying
    (quasi-periodic) LQG: the control recursion runs backwards from k = n_steps + n_tail and the
    filter recursion forwards from k = -n_head, so that the terminal and initial conditions are
    forgotten. Each recursion is run from two bracketing conditions, X = 0 and X = 10 X_lti
    (control, terminal), P = W and P = 10 P_lti (filter, initial), X_lti, P_lti of the
    rotation-averaged LTI design; the Riccati maps are monotone, so the stationary solution lies
    between the two, and the largest relative difference of the resulting gains over the
    returned samples is the stated residual error (``info["control_residual"]``,
    ``info["filter_residual"]``). The tail and head lengths are chosen from the LTI closed-loop
    spectral radii per sample so that these residuals are below ``tol`` (doubled until they are).
    The predicted covariance is propagated through the closed loop from zero at k = -n_head
    (``info["covariance_residual"]``: relative difference to a propagation started at
    -n_head/2, an upper bound of its error).

    Parameters
    ----------
    n_steps : int
        Number of samples the controller will run (the simulator must not run longer).
    tol : float
        Target relative gain residual.
    max_burn_in : int
        Largest tail/head length tried.
    Other parameters
        As :func:`design_periodic_lqg`.

    Returns
    -------
    SampledLqgDesign
        ``kind="finite-horizon"``; ``plant`` holds the samples 0 .. n_steps-1.

    Raises
    ------
    SolverError
        If the residual target is not met within ``max_burn_in``.
    """
    omega, fs, theta0_rad = check_sampled_design(omega_rad_s, sample_rate_hz, theta0_rad, delay_samples)
    n_steps = int(n_steps)
    if n_steps < 1:
        raise ConfigError(f"n_steps must be at least 1, got {n_steps!r}")
    q_rot, r = _default_weights(model, omega, Q, R)
    base = discretize_lab_plant(model, omega, fs, n_samples=1, theta0_rad=theta0_rad)
    h = base.sample_period_s
    v = np.diag(base.V_d)
    v_rot = np.diag([(v[0] + v[1]) / 2, (v[0] + v[1]) / 2, v[2]])
    k_rot, m_rot, p_rot, x_rot, phi, gam, c = _rotating_lti(base, q_rot, r, v_rot)
    rho_c = float(np.max(np.abs(np.linalg.eigvals(phi - gam @ k_rot))))
    rho_f = float(np.max(np.abs(np.linalg.eigvals(phi @ (np.eye(6) - m_rot @ c)))))
    period_est = max(1, round(math.pi * fs / omega))

    def burn(rho):
        return int(min(max_burn_in, math.ceil(1.2 * math.log(tol / 100) / math.log(rho))
                       + 2 * period_est))

    # Riccati and covariance errors contract like rho^2 per sample
    n_tail, n_head = burn(rho_c**2), burn(rho_f**2)
    while True:
        ext = base.span(-n_head, n_head + n_steps + n_tail)
        thetas = ext.thetas_rad
        q_d = _lab_weights(q_rot, thetas, omega, h)
        sp = _scaled_problem(ext, q_d, r * h)
        d, u0, ell, cost = sp["d"], sp["u0"], sp["ell"], sp["cost"]
        t_end = inverse_frame_transform(thetas[-1:] + omega * h, omega)[0]
        x_lti_end = t_end.T @ x_rot @ t_end * np.outer(d, d) / cost
        t_start = frame_transform(thetas[:1], omega)[0]
        p_lti_start = (t_start @ p_rot @ t_start.T) / np.outer(d, d)
        (ka, kb), (xa, _) = _riccati_backward(sp["a"], sp["b"], sp["q"], sp["r"],
                                              np.stack([np.zeros((6, 6)), 10 * x_lti_end]))
        filt = kalman_recursion(sp["a"], sp["c"], sp["w"], sp["v"],
                                np.stack([sp["w"][0], 10 * p_lti_start]), joseph=False)
        (ma, mb), pa = filt.gains, filt.prior_covariances[0]
        sl = slice(n_head, n_head + n_steps)
        ctrl_res = float(np.max(_rel_gain_diff(ka[sl], kb[sl])))
        filt_res = float(np.max(_rel_gain_diff(ma[sl], mb[sl])))
        if (ctrl_res <= tol and filt_res <= tol) or (n_tail >= max_burn_in and n_head >= max_burn_in):
            break
        if ctrl_res > tol:
            n_tail = min(max_burn_in, 2 * n_tail)
        if filt_res > tol:
            n_head = min(max_burn_in, 2 * n_head)
    if ctrl_res > tol or filt_res > tol:
        raise SolverError(f"finite-horizon design: residuals {ctrl_res:.2e} (control), "
                          f"{filt_res:.2e} (filter) above tol = {tol:g} within max_burn_in",
                          status=SolverStatus.NOT_CONVERGED)
    k_all = ka * u0 / d[None, None, :]
    m_all = ma * d[None, :, None] / ell
    # covariance through the closed loop from zero at -n_head and (second of the batch) at -n_head/2
    maps = closed_loop_maps(ext, k_all, m_all, delay_samples=delay_samples)
    dd = np.concatenate([d, d])
    f = maps.transition * (1.0 / dd)[None, :, None] * dd[None, None, :]
    s_n = maps.noise_covariance / np.outer(dd, dd)[None]
    half = n_head // 2
    cur = np.zeros((2, 12, 12))
    cov_pair = np.empty((2, n_steps, 12, 12))
    for k in range(n_head + n_steps):
        if k == half:
            cur[1] = 0.0
        if k >= n_head:
            cov_pair[:, k - n_head] = cur
        cur = f[k] @ cur @ f[k].T + s_n[k]
        cur = 0.5 * (cur + np.swapaxes(cur, 1, 2))
    cov_res = float(np.max(np.linalg.norm(cov_pair[0] - cov_pair[1], axis=(1, 2))
                           / np.linalg.norm(cov_pair[0], axis=(1, 2))))
    cov = cov_pair[0] * np.outer(dd, dd)[None]
    plant = ext.window(n_head, n_head + n_steps)
    info = {"control_residual": ctrl_res, "filter_residual": filt_res,
            "covariance_residual": cov_res, "tail_steps": n_tail, "head_steps": n_head,
            "lti_spectral_radius_control": rho_c, "lti_spectral_radius_filter": rho_f,
            "length_scale_m": ell, "force_scale_N": u0}
    return SampledLqgDesign(
        kind="finite-horizon", plant=plant, K=k_all[sl], M=m_all[sl],
        L=plant.A_d @ m_all[sl], X=xa[sl] * cost / np.outer(d, d)[None],
        P=pa[sl] * np.outer(d, d)[None], Q=q_d[sl], R=r * h, delay_samples=int(delay_samples),
        covariance=cov, closed_loop_multipliers=np.array([], complex),
        control_multipliers=np.array([], complex), filter_multipliers=np.array([], complex),
        info=info)
