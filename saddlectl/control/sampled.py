"""Sampled-data LQG in the lab frame: what an FPGA running at a fixed sample rate executes.

Plant
-----
About the equilibrium (0, 0, z_eq) the lab-frame dynamics are linear and periodic in time,

    dx/dt = A_lab(theta(t)) x + B_lab (u + xi),    theta(t) = theta0 + Omega t,

x = [x, y, z, vx, vy, vz] - s_eq (lab frame, SI), u the electrode force [N] held constant over each
sample (zero-order hold, as the simulator applies it), xi the white force noise (two-sided PSD
S_F [N^2 s] per lab axis, thermal + recoil). Because the saddle pattern rotates rigidly,
x = T(theta) x' with x' the rotating-frame state and dx'/dt = A' x' + B_f R(theta)^T (u + xi), A'
constant; A_lab(theta) = T A' T^-1 + dT/dt T^-1 (checked against the lab Jacobian of the symbolic
model at several angles). Over one sample [t_k, t_k + h], h = 1/fs, this gives exactly

    x_{k+1} = A_d[k] x_k + B_d[k] u_k + w_k,     Cov(w_k) = W_d[k],
    A_d[k] = T(theta_{k+1}) e^{A' h} T(theta_k)^-1,
    B_d[k] = T(theta_{k+1}) Gamma' R(theta_k)^T,
    W_d[k] = T(theta_{k+1}) P_h(theta_k) T(theta_{k+1})^T,

with Gamma' the top-right block of exp([[A', B_f], [0, -Omega J]] h) (the lab-fixed force seen
from the turning frame, R(theta_k + Omega s)^T = e^{-Omega J s} R(theta_k)^T, J the generator of
rotations about z) and P_h(theta_k) = int_0^h e^{A'(h-s)} B_f M(s) B_f^T e^{A'^T (h-s)} ds,
M(s) = R(theta_k + Omega s)^T diag(S_F) R(theta_k + Omega s), obtained exactly from the
exponential of the 45 x 45 Van Loan generator of the pair (vec P, vec M) (the force noise is
anisotropic in the lab - recoil - so M turns with the frame). Every exponential is taken in
units of 1/Omega and Omega-scaled velocities, so the generators are O(1). The detectors sample
y_k = C x_k + v_k at t_k with Var v_k = diag(S_imp) fs (two-sided imprecision PSD integrated
over the sample, as :func:`saddlectl.simulator.simulate` draws it).

The pattern is symmetric under (x, y) -> (-x, -y) and the transverse and axial motions decouple
on the axis, so A_lab(theta + pi) = A_lab(theta); C, S_F and S_imp are lab-fixed. The sampled plant
is therefore N-periodic when the half-turn pi/Omega is N samples.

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
* :class:`PeriodicLqgController`: the simulator's controller protocol.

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
same in both forms.

Cost
----
J = sum_k h (x_k' Q_k x_k + u_k' R u_k) with Q_k = T(theta_k)^-T Q' T(theta_k)^-1, Q' the
rotating-frame weight of :func:`saddlectl.control.lqg.energy_weights` (joules per squared state
unit), R [J/N^2] acting on the lab force (default I / (m Omega^2) as in
:func:`saddlectl.control.lqg.design_lti_lqg`), i.e. the rectangle rule of the continuous cost
of the LTI design.

Energies
--------
:func:`closed_loop_energy` reports, from a covariance at the sample instants, the mean
rotating-frame mechanical energy per axis E_i = (m/2) (|k_i| <x_i'^2> + <v_i'^2>) (the weight of
``energy_weights``; k_i = |A'[3+i, i]| including the centrifugal term; a 1-D oscillator of
stiffness k_i in equilibrium at temperature T has E_i = k_B T), as an effective temperature
E_i / k_B [K] and as a number of quanta E_i / (hbar sqrt(k_i)), and the lab
kinetic temperatures m <v_i^2> / k_B [K].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy import constants as sc
from scipy import linalg, optimize

from saddlectl.control.lqg import energy_weights
from saddlectl.control.riccati import periodic_dare
from saddlectl.errors import ConfigError, SolverError
from saddlectl.frames import (
    ROTATION_GENERATOR,
    frame_transform,
    frame_transform_rate,
    inverse_frame_transform,
    rotation,
)
from saddlectl.physics.setup_noise import force_noise_psd, imprecision_psd
from saddlectl.symbolic.casadi_model import lab_measurement_matrix

__all__ = [
    "PeriodicLqgController",
    "SampledLabPlant",
    "SampledLqgDesign",
    "best_lti_lqg",
    "closed_loop_covariance",
    "closed_loop_energy",
    "commensurate_sample_rates",
    "design_finite_horizon_lqg",
    "design_periodic_lqg",
    "design_sampled_lti_lqg",
    "discretize_lab_plant",
    "simulate_designs",
]

#: Relative tolerance on pi fs / Omega being an integer.
COMMENSURATE_RTOL = 1e-9
#: Largest tolerated relative defect of the rigid-rotation structure of the lab Jacobian.
RIGIDITY_RTOL = 1e-8

def _sym(a: np.ndarray) -> np.ndarray:
    return 0.5 * (a + np.swapaxes(a, -1, -2))


def _state_scale(length_m: float, omega: float) -> np.ndarray:
    return np.array([length_m] * 3 + [length_m * omega] * 3)


# ------------------------------------------------------------------------------------------------
# the sampled plant
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SampledLabPlant:
    """Exact zero-order-hold discretisation of the lab-frame linear plant (see module docstring).

    Attributes
    ----------
    A_d : ndarray (n, 6, 6)
        State transitions x_{k+1} = A_d[k] x_k + ... [1, s, 1/s] (state [m, m/s]).
    B_d : ndarray (n, 6, 3)
        Input matrices for the lab force held over the sample [m/N, m/(N s)].
    W_d : ndarray (n, 6, 6)
        Process-noise covariances of w_k [m^2, m^2/s, m^2/s^2].
    C_d : ndarray (3, 6)
        Measurement matrix y_k = C_d x_k + v_k (lab positions).
    V_d : ndarray (3, 3)
        Measurement-noise covariance diag(S_imp) fs [m^2].
    sample_rate_hz : float
        fs [Hz].
    omega_rad_s : float
        Rotation rate Omega [rad/s].
    theta0_rad : float
        Saddle angle at t = 0 [rad]; sample k is at t_k = k / fs, theta_k = theta0 + Omega t_k.
    thetas_rad : ndarray (n,)
        theta_k of the stored samples [rad].
    k0 : int
        Index of the first stored sample (the stored samples are k0 .. k0 + n - 1).
    A_rot, B_rot : ndarray
        Rotating-frame A' (6x6) [1/s, 1/s^2] and force input B_f (6x3) [1/kg] (rotating
        components) derived from the lab Jacobian.
    force_psd_N2_s, imprecision_psd_m2_s : ndarray (3,)
        Two-sided white force PSD and imprecision PSD per lab axis.
    equilibrium_m : ndarray (3,)
        Lab position of the equilibrium (0, 0, z_eq) [m]; the state is relative to it.
    periodic_samples : int or None
        N if pi fs / Omega is an integer N (within :data:`COMMENSURATE_RTOL`), else None.
    rigidity_defect : float
        max over check angles of ||A_lab(theta) - (T A' T^-1 + dT/dt T^-1)|| / ||A_lab||.
    units : dict
        Units of the fields.
    """

    A_d: np.ndarray
    B_d: np.ndarray
    W_d: np.ndarray
    C_d: np.ndarray
    V_d: np.ndarray
    sample_rate_hz: float
    omega_rad_s: float
    theta0_rad: float
    thetas_rad: np.ndarray
    k0: int
    A_rot: np.ndarray
    B_rot: np.ndarray
    force_psd_N2_s: np.ndarray
    imprecision_psd_m2_s: np.ndarray
    equilibrium_m: np.ndarray
    mass_kg: float
    periodic_samples: int | None
    rigidity_defect: float
    units: dict = field(default_factory=lambda: {
        "state": "m, m, m, m/s, m/s, m/s (lab, relative to the equilibrium)", "input": "N (lab)",
        "measurement": "m (lab)", "sample_rate_hz": "Hz", "omega_rad_s": "rad/s",
        "theta": "rad", "A_rot": "1/s, 1/s^2", "B_rot": "1/kg", "force_psd_N2_s": "N^2 s",
        "imprecision_psd_m2_s": "m^2 s", "V_d": "m^2"}, repr=False)
    _core: Any = field(default=None, repr=False, compare=False)

    @property
    def n_samples(self) -> int:
        """Number of stored samples."""
        return int(self.A_d.shape[0])

    @property
    def sample_period_s(self) -> float:
        """h = 1 / fs [s]."""
        return 1.0 / self.sample_rate_hz

    def matrices(self, k: np.ndarray | int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A_d, B_d, W_d) of arbitrary sample indices k (any integers, not only the stored ones)."""
        ks = np.atleast_1d(np.asarray(k, dtype=np.int64))
        return self._core.matrices(self.theta0_rad + self.omega_rad_s * ks / self.sample_rate_hz)

    def frames(self, k: np.ndarray | int) -> np.ndarray:
        """T(theta_k) (n, 6, 6) of sample indices k."""
        ks = np.atleast_1d(np.asarray(k, dtype=np.int64))
        return frame_transform(self.theta0_rad + self.omega_rad_s * ks / self.sample_rate_hz,
                       self.omega_rad_s)

    def rotating_discretization(self) -> dict[str, np.ndarray]:
        """The theta-independent pieces in the rotating frame: Phi' = e^{A'h}, Gamma', and the
        rotation-averaged noise covariance W' (over theta_k uniformly; x'_{k+1} = Phi' x'_k +
        Gamma' u'_k + w'_k with u'_k = R(theta_k)^T u_k)."""
        core = self._core
        w_avg = core.noise_rotating(np.linspace(0.0, math.pi, 4, endpoint=False)).mean(axis=0)
        return {"Phi": core.phi.copy(), "Gamma": core.gamma.copy(), "W": _sym(w_avg)}


class _LabCore:
    """theta-independent exponentials of one (model, Omega, fs)."""

    def __init__(self, a_rot, b_rot, s_force, omega, h, mass):
        self.omega, self.h = float(omega), float(h)
        d = _state_scale(1.0, omega)
        u0 = mass * omega**2  # force unit: 1 m at the time unit 1/Omega
        a_s = a_rot * (1.0 / d)[:, None] * d[None, :] / omega
        b_s = b_rot * (1.0 / d)[:, None] * (u0 / omega)
        tau = omega * h
        self.phi = linalg.expm(a_s * tau) * d[:, None] * (1.0 / d)[None, :]
        big = np.zeros((9, 9))
        big[:6, :6] = a_s
        big[:6, 6:] = b_s
        big[6:, 6:] = -ROTATION_GENERATOR
        self.gamma = linalg.expm(big * tau)[:6, 6:] * d[:, None] / u0
        # Van Loan pair (vec P, vec M), column-major vec: dP = A P + P A' + B M B', dM = -J M + M J
        eye6, eye3 = np.eye(6), np.eye(3)
        gen = np.zeros((45, 45))
        gen[:36, :36] = np.kron(eye6, a_s) + np.kron(a_s, eye6)
        gen[:36, 36:] = np.kron(b_s, b_s)
        gen[36:, 36:] = -np.kron(eye3, ROTATION_GENERATOR) + np.kron(ROTATION_GENERATOR.T, eye3)
        self._noise_map = linalg.expm(gen * tau)[:36, 36:]
        self._noise_scale = np.outer(d, d) * omega / u0**2  # P = D P_s D, M_s = M Omega / u0^2
        self.s_force = np.asarray(s_force, float)

    def noise_rotating(self, thetas: np.ndarray) -> np.ndarray:
        """P_h(theta_k) (n, 6, 6): noise covariance accumulated over one sample, rotating frame at
        theta_{k+1}."""
        r = rotation(thetas)
        m0 = np.swapaxes(r, 1, 2) @ np.diag(self.s_force) @ r  # R^T S R
        vec_m = m0.transpose(0, 2, 1).reshape(len(thetas), 9)  # column-major
        vec_p = vec_m @ self._noise_map.T
        p = vec_p.reshape(len(thetas), 6, 6).transpose(0, 2, 1)
        return _sym(p * self._noise_scale)

    def matrices(self, thetas: np.ndarray):
        thetas = np.asarray(thetas, float)
        t0 = inverse_frame_transform(thetas, self.omega)
        t1 = frame_transform(thetas + self.omega * self.h, self.omega)
        a_d = t1 @ self.phi @ t0
        b_d = t1 @ self.gamma @ np.swapaxes(rotation(thetas), 1, 2)
        w_d = _sym(t1 @ self.noise_rotating(thetas) @ np.swapaxes(t1, 1, 2))
        return a_d, b_d, w_d


def _half_turn_samples(omega: float, fs: float) -> tuple[float, int]:
    ratio = math.pi * fs / omega
    return ratio, max(1, round(ratio))


def commensurate_sample_rates(omega_rad_s: float, sample_rate_hz: float, count: int = 2) -> list[float]:
    """Sample rates [Hz] nearest to ``sample_rate_hz`` with pi/Omega an integer number of samples.

    fs_N = N Omega / pi for the ``count`` integers N nearest to pi fs / Omega (sorted by distance).
    """
    ratio = math.pi * sample_rate_hz / omega_rad_s
    lo = max(1, math.floor(ratio))
    cands = sorted({n for n in range(lo - count, lo + count + 2) if n >= 1},
                   key=lambda n: abs(n - ratio))[:count]
    return [n * omega_rad_s / math.pi for n in cands]


def _commensurate(omega: float, fs: float) -> int | None:
    ratio, n = _half_turn_samples(omega, fs)
    return n if abs(ratio - n) <= COMMENSURATE_RTOL * ratio else None


def discretize_lab_plant(model, omega_rad_s: float, sample_rate_hz: float,
                         n_samples: int | None = None, theta0_rad: float = 0.0, *,
                         k0: int = 0) -> SampledLabPlant:
    """Exact ZOH discretisation of the lab-frame linear plant about the equilibrium.

    Parameters
    ----------
    model : TrapModel
        Setup with a ``detection`` section.
    omega_rad_s : float
        Constant rotation rate Omega [rad/s].
    sample_rate_hz : float
        Sample rate fs [Hz] (measurement at t_k = k / fs, force held over [t_k, t_{k+1})).
    n_samples : int, optional
        Number of consecutive samples to store (k0 .. k0 + n - 1). Default: the half-turn period
        N = pi fs / Omega when it is an integer (within :data:`COMMENSURATE_RTOL`), else
        ``ConfigError``.
    theta0_rad : float
        Saddle angle at t = 0 [rad] (the simulator's constant schedule starts at 0).
    k0 : int
        First sample index.

    Returns
    -------
    SampledLabPlant

    Raises
    ------
    ConfigError
        Non-positive rate or sample rate, no ``n_samples`` for an incommensurate rate, or no
        detection section.
    SolverError
        The lab Jacobian is not that of a rigidly rotating pattern (relative defect above
        :data:`RIGIDITY_RTOL`).
    """
    omega, fs = float(omega_rad_s), float(sample_rate_hz)
    if omega <= 0 or fs <= 0:
        raise ConfigError(f"omega_rad_s and sample_rate_hz must be positive, got {omega!r}, {fs!r}")
    period = _commensurate(omega, fs)
    if n_samples is None:
        if period is None:
            ratio, _ = _half_turn_samples(omega, fs)
            raise ConfigError(f"n_samples: pi fs / Omega = {ratio:.9g} is not an integer, so the "
                              "sampled plant is not periodic; give n_samples")
        n_samples = period
    if int(n_samples) < 1:
        raise ConfigError(f"n_samples must be at least 1, got {n_samples!r}")
    s_imp = imprecision_psd(model)
    s_force = np.broadcast_to(np.asarray(force_noise_psd(model), float), (3,)).copy()
    eq = np.asarray(model.equilibrium_state, float)

    def lab_a(theta):
        a, b = model.symbolic.lab_jacobians(eq, theta)
        return np.asarray(a), np.asarray(b)

    a_lab0, b_lab0 = lab_a(theta0_rad)
    t_ref = frame_transform(theta0_rad, omega)
    t_dot = frame_transform_rate(theta0_rad, omega)
    r0 = rotation(theta0_rad)
    t_inv = inverse_frame_transform(theta0_rad, omega)
    a_rot = t_inv @ (a_lab0 @ t_ref - t_dot)
    b_rot = t_inv @ b_lab0 @ r0
    defect = 0.0
    for dth in (0.3, 1.1, 2.0):
        th = theta0_rad + dth
        t_th = frame_transform(th, omega)
        t_dot_th = frame_transform_rate(th, omega)
        t_th_inv = inverse_frame_transform(th, omega)
        pred = t_th @ a_rot @ t_th_inv + t_dot_th @ t_th_inv
        a_th, _ = lab_a(th)
        defect = max(defect, float(np.linalg.norm(a_th - pred) / np.linalg.norm(a_th)))
    if defect > RIGIDITY_RTOL:
        raise SolverError(f"the lab Jacobian does not rotate rigidly with the pattern (relative "
                          f"defect {defect:.2e}); the exact rotating-frame discretisation needs it")
    core = _LabCore(a_rot, b_rot, s_force, omega, 1.0 / fs, model.mass_kg)
    ks = k0 + np.arange(int(n_samples))
    thetas = theta0_rad + omega * ks / fs
    a_d, b_d, w_d = core.matrices(thetas)
    return SampledLabPlant(
        A_d=a_d, B_d=b_d, W_d=w_d, C_d=lab_measurement_matrix(), V_d=np.diag(s_imp * fs),
        sample_rate_hz=fs, omega_rad_s=omega, theta0_rad=float(theta0_rad), thetas_rad=thetas,
        k0=int(k0), A_rot=a_rot, B_rot=b_rot, force_psd_N2_s=s_force, imprecision_psd_m2_s=s_imp,
        equilibrium_m=eq[:3].copy(), mass_kg=float(model.mass_kg), periodic_samples=period,
        rigidity_defect=defect, _core=core)


# ------------------------------------------------------------------------------------------------
# design results
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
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

    def energy(self, model) -> dict[str, np.ndarray | float]:
        """:func:`closed_loop_energy` of the predicted covariance."""
        return closed_loop_energy(model, self.plant, self.state_covariance)

    def stationary_initial_states(self, rng: np.random.Generator, n_particles: int
                                  ) -> tuple[np.ndarray, np.ndarray]:
        """Draw states from the predicted closed-loop distribution at sample 0.

        Returns
        -------
        states : ndarray (n_particles, 6)
            Absolute lab states [m, m/s] (for ``simulate(initial=...)``).
        estimates : ndarray (n_particles, 6)
            A priori estimates xhat_{0|-1} relative to the equilibrium (for
            ``PeriodicLqgController(initial_estimate=...)``).
        """
        cov = self.covariance[0]
        scale = np.sqrt(np.maximum(np.diag(cov), 1e-300))
        corr = cov / np.outer(scale, scale)
        w, v = np.linalg.eigh(_sym(corr))
        root = v * np.sqrt(np.clip(w, 0.0, None))
        z = (rng.standard_normal((n_particles, 12)) @ root.T) * scale
        x, e = z[:, :6], z[:, 6:]
        states = x.copy()
        states[:, :3] += self.plant.equilibrium_m
        return states, x - e


# ------------------------------------------------------------------------------------------------
# weights, scalings, covariance propagation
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
    return _sym(np.swapaxes(t_inv, 1, 2) @ q_rot @ t_inv) * h


def _scales(plant: SampledLabPlant):
    """State scale d (x = diag(d) x~), force unit u0, length ell: ell = sqrt(mean S_imp Omega)."""
    ell = float(np.sqrt(np.mean(plant.imprecision_psd_m2_s) * plant.omega_rad_s))
    d = _state_scale(ell, plant.omega_rad_s)
    u0 = plant.mass_kg * ell * plant.omega_rad_s**2
    return d, u0, ell


def _closed_loop_maps(a_d, b_d, w_d, c, v, k_g, m_g, delay):
    """Per-sample closed-loop maps of z = [x; e] (e = x - xhat_{k|k-1}): z+ = F z + G [w; v]."""
    n = a_d.shape[0]
    eye = np.eye(6)
    f = np.zeros((n, 12, 12))
    g = np.zeros((n, 12, 9))
    if delay == 0:
        bk = b_d @ k_g
        f[:, :6, :6] = a_d - bk
        f[:, :6, 6:] = bk @ (eye - m_g @ c)
        f[:, 6:, 6:] = a_d @ (eye - m_g @ c)
        g[:, :6, :6] = eye
        g[:, :6, 6:] = -bk @ m_g
        g[:, 6:, :6] = eye
        g[:, 6:, 6:] = -a_d @ m_g
    else:
        # u_k = -K_k xhat_{k|k-1}: the command computed at k-1 from xhat_{k|k-1}
        ell = a_d @ m_g
        bk = b_d @ k_g
        f[:, :6, :6] = a_d - bk
        f[:, :6, 6:] = bk
        f[:, 6:, 6:] = a_d - ell @ c
        g[:, :6, :6] = eye
        g[:, 6:, :6] = eye
        g[:, 6:, 6:] = -ell
    noise = np.zeros((n, 9, 9))
    noise[:, :6, :6] = w_d
    noise[:, 6:, 6:] = v
    return f, g @ noise @ np.swapaxes(g, 1, 2)


def _stein_doubling(phi: np.ndarray, acc: np.ndarray, max_iter: int = 64) -> np.ndarray:
    """Solution of S = phi S phi' + acc for a stable phi by doubling: S = sum_j phi^j acc phi'^j,
    S <- S + Phi S Phi', Phi <- Phi^2 until ||Phi^(2^j)|| < 1e-17 (quadratic convergence)."""
    s, f = acc.copy(), phi.copy()
    for _ in range(max_iter):
        s = _sym(s + f @ s @ f.T)
        f = f @ f
        if np.linalg.norm(f, 2) < 1e-17:
            return s
    raise SolverError("periodic closed-loop covariance: the doubling iteration did not converge "
                      "(multiplier too close to the unit circle)")


def closed_loop_covariance(plant: SampledLabPlant, K, M, *, delay_samples: int = 0,
                           periodic: bool = True, initial=None) -> tuple[np.ndarray, dict]:
    """Closed-loop covariance of [x_k; e_k] at the sample instants for gains (K_k, M_k).

    Parameters
    ----------
    plant : SampledLabPlant
        The true sampled plant over the n stored samples.
    K, M : ndarray (n, 3, 6), (n, 6, 3)
        Lab-frame gains (see :class:`SampledLqgDesign`).
    delay_samples : {0, 1}
        Controller form.
    periodic : bool
        True: the stationary n-periodic covariance (lifted discrete Lyapunov equation over one
        period, S = Phi S Phi' + S_acc, solved by doubling in scaled units, then propagated; the
        wrap-around residual is returned). False:
        propagate from ``initial`` (12 x 12) at the first stored sample.
    initial : ndarray (12, 12), optional
        Initial covariance for ``periodic=False`` (default zero).

    Returns
    -------
    cov : ndarray (n, 12, 12)
        [m^2, ...]; e_k = x_k - xhat_{k|k-1}.
    info : dict
        ``multipliers`` (closed-loop monodromy eigenvalues, periodic only) and ``wrap_residual``
        (relative mismatch of the propagated covariance after one period).

    Raises
    ------
    SolverError
        The periodic closed loop is not stable (a multiplier on or outside the unit circle).
    """
    if delay_samples not in (0, 1):
        raise ConfigError(f"delay_samples must be 0 or 1, got {delay_samples!r}")
    n = plant.n_samples
    K, M = np.asarray(K, float), np.asarray(M, float)
    f, s = _closed_loop_maps(plant.A_d, plant.B_d, plant.W_d, plant.C_d, plant.V_d, K, M,
                             delay_samples)
    d, _, _ = _scales(plant)
    dd = np.concatenate([d, d])
    f_s = f * (1.0 / dd)[None, :, None] * dd[None, None, :]
    s_s = s / np.outer(dd, dd)[None]
    info: dict = {}
    cov = np.empty((n, 12, 12))
    if periodic:
        phi = np.eye(12)
        acc = np.zeros((12, 12))
        for k in range(n):
            phi = f_s[k] @ phi
            acc = f_s[k] @ acc @ f_s[k].T + s_s[k]
        mult = np.linalg.eigvals(phi)
        mult = mult[np.argsort(-np.abs(mult))]
        info["multipliers"] = mult
        if np.max(np.abs(mult)) >= 1.0:
            raise SolverError(f"the sampled closed loop is unstable (largest multiplier modulus "
                              f"{np.max(np.abs(mult)):.6g})")
        cur = _stein_doubling(phi, acc)
    else:
        cur = (np.zeros((12, 12)) if initial is None
               else np.asarray(initial, float) / np.outer(dd, dd))
    start = cur
    for k in range(n):
        cov[k] = cur
        cur = _sym(f_s[k] @ cur @ f_s[k].T + s_s[k])
    if periodic:
        info["wrap_residual"] = float(np.linalg.norm(cur - start) / np.linalg.norm(start))
    return cov * np.outer(dd, dd)[None], info


def closed_loop_energy(model, plant: SampledLabPlant, state_covariance) -> dict[str, Any]:
    """Energies of lab-state covariances at the sample instants (see the module docstring).

    Parameters
    ----------
    model : TrapModel
    plant : SampledLabPlant
        Gives theta_k of the covariances (its stored samples).
    state_covariance : ndarray (n, 6, 6)
        Covariance of the lab state x_k (relative to the equilibrium) at the stored samples.

    Returns
    -------
    dict
        ``energy_J`` (3,) mean rotating-frame energy per axis x', y', z' [J] (averaged over the
        samples), ``temperature_K`` (3,) E_i / k_B, ``total_energy_J``, ``total_temperature_K``
        (sum of the three / k_B), ``quanta`` (3,) E_i / (hbar sqrt(k_i)),
        ``frequencies_rad_s`` (3,) sqrt(k_i), ``kinetic_temperature_K`` (3,) lab m <v_i^2> / k_B,
        ``energy_per_sample_J`` (n, 3).
    """
    cov = np.asarray(state_covariance, float)
    q = energy_weights(model, plant.omega_rad_s)
    t_inv = inverse_frame_transform(plant.thetas_rad[: cov.shape[0]], plant.omega_rad_s)
    rot = t_inv @ cov @ np.swapaxes(t_inv, 1, 2)
    diag = np.diagonal(rot, axis1=1, axis2=2)
    qd = np.diag(q)
    per = diag[:, :3] * qd[:3] + diag[:, 3:] * qd[3:]
    e = per.mean(axis=0)
    freq = np.sqrt(2.0 * qd[:3] / model.mass_kg)
    kin = model.mass_kg * np.diagonal(cov, axis1=1, axis2=2)[:, 3:].mean(axis=0) / sc.k
    return {"energy_J": e, "temperature_K": e / sc.k, "total_energy_J": float(e.sum()),
            "total_temperature_K": float(e.sum() / sc.k), "quanta": e / (sc.hbar * freq),
            "frequencies_rad_s": freq, "kinetic_temperature_K": kin, "energy_per_sample_J": per}


# ------------------------------------------------------------------------------------------------
# periodic design
# ------------------------------------------------------------------------------------------------


def _scaled_problem(plant, q_d, r_d):
    d, u0, ell = _scales(plant)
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
    delay_samples : {0, 1}
        Controller form used for the predicted covariance (module docstring).
    theta0_rad : float
        Saddle angle at t = 0 [rad].

    Returns
    -------
    SampledLqgDesign
        ``kind="periodic"``. ``control_multipliers`` and ``filter_multipliers`` come from
        :func:`periodic_dare`, ``closed_loop_multipliers`` independently from the monodromy of
        the 12-dimensional closed loop; ``info`` has the Riccati residuals.

    Raises
    ------
    ConfigError
        pi fs / Omega is not an integer (the message gives the nearest compatible rates; use
        :func:`design_finite_horizon_lqg` otherwise).
    """
    period = _commensurate(float(omega_rad_s), float(sample_rate_hz))
    if period is None:
        ratio, _ = _half_turn_samples(float(omega_rad_s), float(sample_rate_hz))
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
    k_g = np.array(ctrl.K) * u0 / d[None, None, :]
    x_r = np.array(ctrl.X) * cost / np.outer(d, d)[None]
    m_g = np.array(filt.M) * d[None, :, None] / ell
    l_g = np.array(filt.L) * d[None, :, None] / ell
    p_r = np.array(filt.X) * np.outer(d, d)[None]
    cov, cinfo = closed_loop_covariance(plant, k_g, m_g, delay_samples=delay_samples)
    info = {"control_residual": ctrl.residual, "filter_residual": filt.residual,
            "covariance_wrap_residual": cinfo["wrap_residual"], "length_scale_m": ell,
            "force_scale_N": u0, "cost_scale": cost, "period_samples": period}
    return SampledLqgDesign(
        kind="periodic", plant=plant, K=k_g, M=m_g, L=l_g, X=x_r, P=p_r, Q=q_d, R=r_d,
        delay_samples=int(delay_samples), covariance=cov,
        closed_loop_multipliers=cinfo["multipliers"],
        control_multipliers=np.asarray(ctrl.closed_loop_multipliers),
        filter_multipliers=np.asarray(filt.closed_loop_multipliers), info=info)


# ------------------------------------------------------------------------------------------------
# LTI designs in the rotating frame, expressed in the lab
# ------------------------------------------------------------------------------------------------


def _nondimensional_dare(a, b, q, r, d, u0):
    """Stabilising X of the DARE in units x = diag(d) x~, u = u0 u~ (X = D^-1 X~ D^-1)."""
    di = 1.0 / d
    a_s = a * di[:, None] * d[None, :]
    b_s = b * di[:, None] * u0
    q_s = q * np.outer(d, d)
    cost = float(np.linalg.norm(q_s, 2))
    x_s = linalg.solve_discrete_are(a_s, b_s, q_s / cost, r * u0**2 / cost)
    return cost * x_s / np.outer(d, d)


def _rotating_lti(plant: SampledLabPlant, q_rot, r, v_rot):
    """Discrete LTI LQG in the rotating frame: x'_{k+1} = Phi x' + Gamma u' + w', y' = [I 0] x' + v'.

    Returns K' (u' = -K' xhat'), M' (filter gain), P' (a priori covariance), X'.
    """
    rd = plant.rotating_discretization()
    phi, gam, w_avg = rd["Phi"], rd["Gamma"], rd["W"]
    h = plant.sample_period_s
    d, u0, ell = _scales(plant)
    x = _nondimensional_dare(phi, gam, q_rot * h, r * h, d, u0)
    k = np.linalg.solve(r * h + gam.T @ x @ gam, gam.T @ x @ phi)
    c = lab_measurement_matrix()
    # filter by duality: a priori P from the DARE (Phi', C', W, V) in units x = D x~, y = ell y~
    p = _nondimensional_dare(phi.T, c.T, w_avg, v_rot, 1.0 / d, 1.0 / ell)
    m = p @ c.T @ np.linalg.inv(c @ p @ c.T + v_rot)
    return k, m, p, x, phi, gam, c


def _monodromy_eigvals(mats: np.ndarray, omega: float) -> np.ndarray:
    """Eigenvalues of mats[n-1] ... mats[0] (lab 6 x 6, taken in Omega-scaled velocity units)."""
    d = _state_scale(1.0, omega)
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
    SampledLqgDesign
        ``kind="lti"``; ``P`` holds the a priori covariances of the design's own (averaged) model,
        transformed to the lab.
    """
    period = _commensurate(float(omega_rad_s), float(sample_rate_hz))
    if period is None:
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
    cov, cinfo = closed_loop_covariance(plant, k_g, m_g, delay_samples=delay_samples)
    ctrl_mult = _monodromy_eigvals(plant.A_d - plant.B_d @ k_g, plant.omega_rad_s)
    filt_mult = _monodromy_eigvals(plant.A_d - l_g @ plant.C_d, plant.omega_rad_s)
    return SampledLqgDesign(
        kind="lti", plant=plant, K=k_g, M=m_g, L=l_g,
        X=np.swapaxes(t_inv, 1, 2) @ x_rot @ t_inv, P=t @ p_rot @ np.swapaxes(t, 1, 2),
        Q=_lab_weights(q_rot, plant.thetas_rad, plant.omega_rad_s, h), R=r * h,
        delay_samples=int(delay_samples), covariance=cov,
        closed_loop_multipliers=cinfo["multipliers"],
        control_multipliers=ctrl_mult, filter_multipliers=filt_mult,
        info={"assumed_noise_m2": v_rot, "K_rot": k_rot, "M_rot": m_rot, "P_rot": p_rot,
              "X_rot": x_rot, "covariance_wrap_residual": cinfo["wrap_residual"],
              "period_samples": plant.n_samples})


def best_lti_lqg(model, omega_rad_s: float, sample_rate_hz: float, *, Q=None, R=None,
                 delay_samples: int = 0, theta0_rad: float = 0.0, xatol: float = 1e-3
                 ) -> SampledLqgDesign:
    """The best LTI rotating-frame design in the sense used for the periodic-vs-LTI comparison.

    "Best LTI" = the :func:`design_sampled_lti_lqg` whose assumed transverse measurement noise
    v (isotropic, diag(v, v, V_z): the only rotation-invariant choices, so the design stays time
    invariant in the rotating frame) minimises the *predicted true* total closed-loop energy
    (:func:`closed_loop_energy`, on the periodic plant), v searched on a log scale over
    [min(V_x, V_y) / 4, 4 max(V_x, V_y)] (bounded Brent, tolerance ``xatol`` in ln v). This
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
        return design(lnv).energy(model)["total_energy_J"]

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
                        "energy_best_J": best.energy(model)["total_energy_J"],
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


def _kalman_forward(a, c, w, v, p_start):
    """Forward a priori covariance recursions from a batch p_start (j, 6, 6); returns the
    measurement-update gains M (j, n, 6, p) and the a priori P (j, n, 6, 6)."""
    n, nb = a.shape[0], p_start.shape[0]
    ms = np.empty((nb, n, a.shape[1], c.shape[0]))
    ps = np.empty((nb, n, a.shape[1], a.shape[1]))
    p = p_start
    for k in range(n):
        cp = c @ p  # (j, p, 6)
        m = np.swapaxes(np.linalg.solve(v + cp @ c.T, cp), 1, 2)
        ms[:, k], ps[:, k] = m, p
        p = a[k] @ (p - m @ cp) @ a[k].T + w[k]
        p = 0.5 * (p + np.swapaxes(p, 1, 2))
    return ms, ps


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
    omega, fs = float(omega_rad_s), float(sample_rate_hz)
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
        ks = np.arange(-n_head, n_steps + n_tail)
        a_d, b_d, w_d = base._core.matrices(theta0_rad + omega * ks / fs)
        thetas = theta0_rad + omega * ks / fs
        ext = replace(base, A_d=a_d, B_d=b_d, W_d=w_d, thetas_rad=thetas, k0=int(-n_head))
        q_d = _lab_weights(q_rot, thetas, omega, h)
        sp = _scaled_problem(ext, q_d, r * h)
        d, u0, ell, cost = sp["d"], sp["u0"], sp["ell"], sp["cost"]
        t_end = inverse_frame_transform(thetas[-1:] + omega * h, omega)[0]
        x_lti_end = t_end.T @ x_rot @ t_end * np.outer(d, d) / cost
        t_start = frame_transform(thetas[:1], omega)[0]
        p_lti_start = (t_start @ p_rot @ t_start.T) / np.outer(d, d)
        (ka, kb), (xa, _) = _riccati_backward(sp["a"], sp["b"], sp["q"], sp["r"],
                                              np.stack([np.zeros((6, 6)), 10 * x_lti_end]))
        (ma, mb), (pa, _) = _kalman_forward(sp["a"], sp["c"], sp["w"], sp["v"],
                                            np.stack([sp["w"][0], 10 * p_lti_start]))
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
                          f"{filt_res:.2e} (filter) above tol = {tol:g} within max_burn_in")
    k_all = ka * u0 / d[None, None, :]
    m_all = ma * d[None, :, None] / ell
    # covariance through the closed loop from zero at -n_head and (second of the batch) at -n_head/2
    f, s_n = _closed_loop_maps(a_d, b_d, w_d, ext.C_d, ext.V_d, k_all, m_all, delay_samples)
    dd = np.concatenate([d, d])
    f = f * (1.0 / dd)[None, :, None] * dd[None, None, :]
    s_n = s_n / np.outer(dd, dd)[None]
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
    plant = replace(ext, A_d=a_d[sl], B_d=b_d[sl], W_d=w_d[sl], thetas_rad=thetas[sl], k0=0,
                    periodic_samples=_commensurate(omega, fs))
    info = {"control_residual": ctrl_res, "filter_residual": filt_res,
            "covariance_residual": cov_res, "tail_steps": n_tail, "head_steps": n_head,
            "lti_spectral_radius_control": rho_c, "lti_spectral_radius_filter": rho_f,
            "length_scale_m": ell, "force_scale_N": u0}
    return SampledLqgDesign(
        kind="finite-horizon", plant=plant, K=k_all[sl], M=m_all[sl],
        L=a_d[sl] @ m_all[sl], X=xa[sl] * cost / np.outer(d, d)[None],
        P=pa[sl] * np.outer(d, d)[None], Q=q_d[sl], R=r * h, delay_samples=int(delay_samples),
        covariance=cov, closed_loop_multipliers=np.array([], complex),
        control_multipliers=np.array([], complex), filter_multipliers=np.array([], complex),
        info=info)


# ------------------------------------------------------------------------------------------------
# controller
# ------------------------------------------------------------------------------------------------


class PeriodicLqgController:
    """Sampled lab-frame LQG for :func:`saddlectl.simulator.simulate` (controller protocol).

    Sample k (t_k = k / fs, k = round(t fs)) uses the gains of index ``k mod N`` (periodic and
    LTI designs) or ``k`` (finite-horizon designs). The state is the lab state relative to the
    equilibrium (0, 0, z_eq). Run it with ``simulate(..., controller=ctrl, sample_rate_hz=fs,
    delay_samples=design.delay_samples)`` and an integrator step with 1 / (fs dt_s) an integer.

    Parameters
    ----------
    design : SampledLqgDesign
    n_particles : int
    initial_estimate : ndarray (n_particles, 6), optional
        A priori estimate xhat_{0|-1} used by :meth:`reset` (default zero), e.g. from
        :meth:`SampledLqgDesign.stationary_initial_states`.

    Notes
    -----
    The controller does not see the simulator's force clipping (``force_limit_N``); escaped
    particles (NaN rows) are fed zeros.
    """

    def __init__(self, design: SampledLqgDesign, n_particles: int, initial_estimate=None):
        self.design = design
        self.n_particles = int(n_particles)
        self.fs = design.plant.sample_rate_hz
        self.equilibrium = design.plant.equilibrium_m
        self._a, self._b = design.plant.A_d, design.plant.B_d
        self._c = design.plant.C_d
        self._kt = np.swapaxes(design.K, 1, 2).copy()
        self._mt = np.swapaxes(design.M, 1, 2).copy()
        self._lt = np.swapaxes(design.L, 1, 2).copy()
        self._at = np.swapaxes(self._a, 1, 2).copy()
        self._bt = np.swapaxes(self._b, 1, 2).copy()
        self.initial_estimate = (None if initial_estimate is None
                                 else np.array(initial_estimate, float, copy=True))
        if self.initial_estimate is not None and self.initial_estimate.shape != (self.n_particles, 6):
            raise ConfigError(f"initial_estimate: expected shape ({self.n_particles}, 6), got "
                              f"{self.initial_estimate.shape}")
        self.reset()

    def reset(self) -> None:
        """Restart at sample 0 with the initial estimate and no pending command."""
        self.x_hat = (np.zeros((self.n_particles, 6)) if self.initial_estimate is None
                      else self.initial_estimate.copy())
        self.u_applied = np.zeros((self.n_particles, 3))
        self._last_k = -1

    def _index(self, k: int) -> int:
        n = self.design.n_gains
        if self.design.periodic:
            return k % n
        if k >= n:
            raise SolverError(f"the finite-horizon design has {n} samples; the run needs more "
                              "(increase n_steps)")
        return k

    def step(self, t: float, y: np.ndarray) -> np.ndarray:
        """Force [N] (n_particles, 3) for the measured lab positions y [m] at time t [s]."""
        kf = t * self.fs
        k = round(kf)
        if abs(kf - k) > 1e-6 or k != self._last_k + 1:
            raise ConfigError(f"controller called at t = {t:.9g} s (sample {kf:.6f}) after sample "
                              f"{self._last_k}: the simulator's sample period must be 1/fs = "
                              f"{1 / self.fs:.9g} s (choose dt_s with 1/(fs dt_s) an integer)")
        self._last_k = k
        i = self._index(k)
        y_rel = np.nan_to_num(np.asarray(y, float) - self.equilibrium)
        innov = y_rel - self.x_hat[:, :3]  # C = [I 0]
        if self.design.delay_samples == 0:
            x_f = self.x_hat + innov @ self._mt[i]
            u = -x_f @ self._kt[i]
            self.x_hat = x_f @ self._at[i] + u @ self._bt[i]
            self.u_applied = u
            return u
        # predictor form: u_applied is the command applied during this sample
        self.x_hat = self.x_hat @ self._at[i] + self.u_applied @ self._bt[i] + innov @ self._lt[i]
        u_next = -self.x_hat @ self._kt[self._index(k + 1) if self.design.periodic
                                        else min(k + 1, self.design.n_gains - 1)]
        self.u_applied = u_next
        return u_next


# ------------------------------------------------------------------------------------------------
# running designs on the simulator
# ------------------------------------------------------------------------------------------------


def simulate_designs(model, designs: dict[str, SampledLqgDesign], *, n_particles: int,
                     duration_s: float, dt_s: float, seed: int, plant: str = "full",
                     warmup_s: float = 0.0) -> dict[str, dict[str, Any]]:
    """Run periodic / LTI designs on :func:`saddlectl.simulator.simulate` and compare with the prediction.

    Each design starts from its own predicted stationary distribution at sample 0
    (:meth:`SampledLqgDesign.stationary_initial_states`, drawn with ``seed``) and is simulated with
    the same simulator ``seed`` (common random numbers), the integrator step ``dt_s`` (1/(fs dt_s)
    must be an integer) and the chosen ``plant``; samples before ``warmup_s`` are discarded.

    Returns
    -------
    dict
        Per design: ``simulated_energy_J`` (3,), ``simulated_energy_sigma_J`` (3,) (std over
        particles of the per-particle time average / sqrt(n)), ``predicted_energy_J`` (3,) (at the
        same samples), the same in kelvin (``*_temperature_K``), ``simulated_quanta``,
        ``predicted_quanta``, ``survived`` (fraction) and ``per_particle_energy_J``
        (n_particles, 3).
    """
    from saddlectl.simulator.core import simulate

    out: dict[str, dict[str, Any]] = {}
    for name, des in designs.items():
        fs = des.plant.sample_rate_hz
        chunk = round(1.0 / (fs * dt_s))
        if abs(chunk * fs * dt_s - 1.0) > 1e-9:
            raise ConfigError(f"dt_s: 1/(fs dt_s) = {1 / (fs * dt_s):.9g} must be an integer")
        states, estimates = des.stationary_initial_states(np.random.default_rng(seed), n_particles)
        ctrl = PeriodicLqgController(des, n_particles, initial_estimate=estimates)
        ds = simulate(model, omega=des.plant.omega_rad_s, duration_s=duration_s, dt_s=dt_s,
                      n_particles=n_particles, seed=seed, plant=plant, controller=ctrl,
                      sample_rate_hz=fs, delay_samples=des.delay_samples, initial=states,
                      save_every=chunk)
        x = np.concatenate([ds["position"].values - des.plant.equilibrium_m,
                            ds["velocity"].values], axis=-1)[:-1]
        ks = np.arange(x.shape[0])
        keep = ks >= round(warmup_s * fs)
        alive = np.asarray(ds["survived"].values, bool)
        t_inv = inverse_frame_transform(des.plant.theta0_rad + des.plant.omega_rad_s * ks / fs,
                            des.plant.omega_rad_s)
        rot = np.einsum("tij,tpj->tpi", t_inv[keep], x[keep][:, alive])
        q = np.diag(energy_weights(model, des.plant.omega_rad_s))
        e = (rot[..., :3] ** 2 * q[:3] + rot[..., 3:] ** 2 * q[3:]).mean(axis=0)
        pred_all = des.energy(model)
        per = pred_all["energy_per_sample_J"]
        idx = ks[keep] % des.n_gains if des.periodic else ks[keep]
        pred = per[idx].mean(axis=0)
        sim = e.mean(axis=0)
        sig = e.std(axis=0, ddof=1) / math.sqrt(e.shape[0])
        freq = pred_all["frequencies_rad_s"]
        out[name] = {"simulated_energy_J": sim, "simulated_energy_sigma_J": sig,
                     "predicted_energy_J": pred, "simulated_temperature_K": sim / sc.k,
                     "simulated_temperature_sigma_K": sig / sc.k,
                     "predicted_temperature_K": pred / sc.k,
                     "simulated_quanta": sim / (sc.hbar * freq),
                     "predicted_quanta": pred / (sc.hbar * freq),
                     "survived": float(alive.mean()), "per_particle_energy_J": e}
    return out
