"""The sampled lab-frame plant: zero-order hold and Van Loan discretization (one plant, one routine).

Plant
-----
About the on-axis equilibrium (0, 0, z_eq) the lab-frame deviation x = [x, y, z, vx, vy, vz] - s_eq
[m, m/s] obeys

    dx/dt = A_lab(theta(t)) x + B_lab (u + xi),    B_lab = [0; I/m],

u the electrode force [N] held constant over each sample [t_k, t_k + h], h = 1/fs (zero-order hold,
as the simulator applies it), xi the white force noise of two-sided PSD S_F [N^2 s] per lab axis
(gas + recoil, :attr:`saddlectl.model.TrapModel.force_psd_two_sided`). Over one sample

    x_{k+1} = A_d[k] x_k + B_d[k] u_k + w_k,   Cov(w_k) = W_d[k],   y_k = C_d x_k + v_k,

with C_d = [I 0] and Cov(v_k) = V_d = diag(S_imp) fs (the two-sided imprecision PSD [m^2 s]
integrated over a sample, as :func:`saddlectl.simulator.simulate` draws it). One type,
:class:`SampledLabPlant`, holds these matrices for both constructions:

* :func:`discretize_lab_plant`: constant Omega, exact. The saddle pattern rotates rigidly, so
  x = T(theta) x' with x' the rotating-frame state and dx'/dt = A' x' + B_f R(theta)^T (u + xi),
  A' constant (A_lab(theta) = T A' T^-1 + dT/dt T^-1, checked against the lab Jacobian at several
  angles). Then

      A_d[k] = T(theta_{k+1}) e^{A' h} T(theta_k)^-1,
      B_d[k] = T(theta_{k+1}) Gamma' R(theta_k)^T,
      W_d[k] = T(theta_{k+1}) P_h(theta_k) T(theta_{k+1})^T,

  Gamma' = int_0^h e^{A'(h-s)} B_f e^{-Omega J s} ds (the lab-fixed force seen from the turning
  frame, R(theta_k + Omega s)^T = e^{-Omega J s} R(theta_k)^T, J the generator of rotations about z)
  and P_h(theta_k) = int_0^h e^{A'(h-s)} B_f M(s) B_f^T e^{A'^T (h-s)} ds with
  M(s) = R(theta_k + Omega s)^T diag(S_F) R(theta_k + Omega s): the force noise is anisotropic in the
  lab (recoil), so it turns with the frame. The theta-independent part is
  :class:`RotatingFrameSampler`. The pattern is symmetric under (x, y) -> (-x, -y), so
  A_lab(theta + pi) = A_lab(theta) and the plant is N-periodic when the half-turn pi/Omega is N
  samples.
* :func:`sampled_lab_plant`: Omega(t) from a :class:`~saddlectl.drive.Drive` (constant or
  piecewise linear, e.g. a protocol's ``drive``, or modulated or callable).
  Samples over which Omega is constant take the exact rotating-frame route above; on the others each
  sample is split into ``substeps`` pieces with A_lab frozen at the piece's midpoint angle (the
  exponential midpoint rule, second order in h / substeps), exact on each piece, and the pieces are
  composed.

Van Loan
--------
Every exponential is one call of :func:`van_loan`, the block-triangular exponential

    exp([[A, B], [0, S]] tau) = [[e^{A tau}, int_0^tau e^{A (tau - s)} B e^{S s} ds], [0, e^{S tau}]]

(C. F. Van Loan, IEEE Trans. Autom. Control 23 (1978) 395, Theorem 1), batched over pieces:

* zero-order hold: (A, B, S = 0), or S = -Omega J for the force seen from the rotating frame;
* constant noise intensity N: (-A, N, A^T), whose integral F gives int_0^tau e^{A s} N e^{A^T s} ds
  = e^{A tau} F;
* turning noise intensity M(s) (constant Omega): the Lyapunov operator acting on vec P, the input
  B_f (x) B_f and the rotation of vec M, a 45 x 45 exponential taken once per (A', Omega, h).

Exponentials are taken in units of a rate w (Omega for constant plants, the trap's rate scale for
protocols) and w-scaled velocities, so that the generators are O(1).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from saddlectl.checks import finite_number, positive_number
from saddlectl.drive import Drive
from saddlectl.errors import ConfigError, SolverError, show_value
from saddlectl.frames import (
    ROTATION_GENERATOR,
    frame_transform,
    frame_transform_rate,
    inverse_frame_transform,
    rotation,
)
from saddlectl.linalg.scaling import state_scale
from saddlectl.linalg.symmetric import symmetrize
from saddlectl.linalg.van_loan import van_loan
from saddlectl.linear.lab import linearization
from saddlectl.symbolic.casadi_model import lab_measurement_matrix

__all__ = [
    "COMMENSURATE_RTOL",
    "RIGIDITY_RTOL",
    "PlantScales",
    "RotatingFrameSampler",
    "SampleMatrices",
    "SampledLabPlant",
    "check_sampled_design",
    "commensurate_period",
    "commensurate_sample_rates",
    "discretize_lab_plant",
    "measurement_noise_covariance",
    "sampled_lab_plant",
]

#: Relative tolerance on pi fs / Omega being an integer.
COMMENSURATE_RTOL = 1e-9
#: Most samples per half-turn pi/Omega of a sampled design (each sample stores its 6 x 6 matrices).
MAX_HALF_TURN_SAMPLES = 10_000
#: Largest tolerated relative defect of the rigid-rotation structure of the lab Jacobian.
RIGIDITY_RTOL = 1e-8


# ------------------------------------------------------------------------------------------------
# constant Omega: the rotating-frame route
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SampleMatrices:
    """Per-sample matrices of the sampled plant (lab frame, see the module docstring).

    Attributes
    ----------
    A_d : ndarray (n, 6, 6)
        State transitions [1, s, 1/s].
    B_d : ndarray (n, 6, 3)
        Responses to the lab force held over the sample [m/N, m/(N s)].
    W_d : ndarray (n, 6, 6)
        Process-noise covariances [m^2, m^2/s, m^2/s^2].
    """

    A_d: np.ndarray
    B_d: np.ndarray
    W_d: np.ndarray


class RotatingFrameSampler:
    """The theta-independent exponentials of the sampled plant at one constant Omega.

    Parameters
    ----------
    a_rot : ndarray (6, 6)
        Rotating-frame A' [1/s, 1/s^2].
    b_rot : ndarray (6, 3)
        Force input B_f [1/kg] (rotating components).
    force_psd_N2_s : array_like (3,)
        Two-sided white force PSD per lab axis [N^2 s].
    omega_rad_s : float
        Rotation rate Omega [rad/s] (0 allowed).
    sample_period_s : float
        h [s].
    mass_kg : float
        Particle mass [kg] (sets the force unit of the scaled exponentials).
    rate_scale_rad_s : float, optional
        Rate w [rad/s] of the scaled units (default Omega; required if Omega = 0).
    rigidity_defect : float
        Relative defect of the rigid rotation found when A' was derived (recorded only).

    Attributes
    ----------
    transition : ndarray (6, 6)
        Phi' = e^{A' h}.
    input_response : ndarray (6, 3)
        Gamma' = int_0^h e^{A'(h-s)} B_f e^{-Omega J s} ds [s^2/kg, s/kg].
    """

    def __init__(self, a_rot, b_rot, force_psd_N2_s, omega_rad_s: float, sample_period_s: float, *,
                 mass_kg: float, rate_scale_rad_s: float | None = None, rigidity_defect: float = 0.0):
        self.a_rot, self.b_rot = np.asarray(a_rot, float), np.asarray(b_rot, float)
        self.omega, self.h = float(omega_rad_s), float(sample_period_s)
        rate = self.omega if rate_scale_rad_s is None else float(rate_scale_rad_s)
        if not rate > 0:
            raise ConfigError(f"rate_scale_rad_s: got {rate!r}, expected a positive rate (give one "
                              "when Omega = 0)")
        self.rate, self.rigidity_defect = rate, float(rigidity_defect)
        self.force_psd = np.broadcast_to(np.asarray(force_psd_N2_s, float), (3,)).copy()
        d = state_scale(1.0, rate)
        u0 = mass_kg * rate**2  # force unit: 1 m at the time unit 1/w
        a_s = self.a_rot * (1.0 / d)[:, None] * d[None, :] / rate
        b_s = self.b_rot * (1.0 / d)[:, None] * (u0 / rate)
        tau = rate * self.h
        turn = -(self.omega / rate) * ROTATION_GENERATOR
        hold = van_loan(a_s, b_s, tau, s=turn)
        self.transition = hold.exponential * d[:, None] * (1.0 / d)[None, :]
        self.input_response = hold.integral * d[:, None] / u0
        # Van Loan pair (vec P, vec M), column-major vec: dP = A P + P A' + B M B', dM = S M + M S'
        eye6, eye3 = np.eye(6), np.eye(3)
        lyap = np.kron(eye6, a_s) + np.kron(a_s, eye6)
        ad = np.kron(eye3, turn) + np.kron(turn, eye3)
        self._noise_map = van_loan(lyap, np.kron(b_s, b_s), tau, s=ad).integral
        self._noise_scale = np.outer(d, d) * rate / u0**2  # P = D P_s D, M_s = M w / u0^2

    def noise_covariance(self, thetas_rad) -> np.ndarray:
        """P_h(theta_k) (n, 6, 6): noise accumulated over one sample from theta_k, in the
        rotating frame at theta_{k+1} [m^2, m^2/s, m^2/s^2]."""
        thetas = np.atleast_1d(np.asarray(thetas_rad, float))
        r = rotation(thetas)
        m0 = np.swapaxes(r, 1, 2) @ np.diag(self.force_psd) @ r  # R^T S R
        vec_m = m0.transpose(0, 2, 1).reshape(len(thetas), 9)  # column-major
        vec_p = vec_m @ self._noise_map.T
        p = vec_p.reshape(len(thetas), 6, 6).transpose(0, 2, 1)
        return symmetrize(p * self._noise_scale)

    def averaged_noise_covariance(self) -> np.ndarray:
        """P_h averaged over theta_k (uniformly; exact with 4 angles, the noise has harmonics 0 and
        2 theta) (6, 6) [m^2, m^2/s, m^2/s^2]."""
        return symmetrize(self.noise_covariance(np.linspace(0.0, math.pi, 4, endpoint=False)).mean(axis=0))

    def lab_matrices(self, thetas_rad) -> SampleMatrices:
        """Lab-frame (A_d, B_d, W_d) of the samples starting at the angles ``thetas_rad`` [rad]."""
        thetas = np.atleast_1d(np.asarray(thetas_rad, float))
        t0 = inverse_frame_transform(thetas, self.omega)
        t1 = frame_transform(thetas + self.omega * self.h, self.omega)
        a_d = t1 @ self.transition @ t0
        b_d = t1 @ self.input_response @ np.swapaxes(rotation(thetas), 1, 2)
        w_d = symmetrize(t1 @ self.noise_covariance(thetas) @ np.swapaxes(t1, 1, 2))
        return SampleMatrices(A_d=a_d, B_d=b_d, W_d=w_d)


def _rotating_model(lab_jacobian: Callable[[float], np.ndarray], b_lab, theta_ref: float,
                    omega: float) -> tuple[np.ndarray, np.ndarray, float]:
    """A' and B_f from the lab Jacobian at theta_ref, and the rigidity defect at three other angles."""
    t_ref = frame_transform(theta_ref, omega)
    t_inv = inverse_frame_transform(theta_ref, omega)
    a_rot = t_inv @ (lab_jacobian(theta_ref) @ t_ref - frame_transform_rate(theta_ref, omega))
    b_rot = t_inv @ np.asarray(b_lab, float) @ rotation(theta_ref)
    defect = 0.0
    for dth in (0.3, 1.1, 2.0):
        th = theta_ref + dth
        t_th_inv = inverse_frame_transform(th, omega)
        pred = frame_transform(th, omega) @ a_rot @ t_th_inv + frame_transform_rate(th, omega) @ t_th_inv
        a_th = lab_jacobian(th)
        defect = max(defect, float(np.linalg.norm(a_th - pred) / np.linalg.norm(a_th)))
    if defect > RIGIDITY_RTOL:
        raise SolverError(f"the lab Jacobian does not rotate rigidly with the pattern (relative "
                          f"defect {defect:.2e}); the exact rotating-frame discretization needs it")
    return a_rot, b_rot, defect


# ------------------------------------------------------------------------------------------------
# the plant
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PlantScales:
    """Natural units of a sampled plant (its problems are O(1) in them).

    Attributes
    ----------
    length_m : float
        ell = sqrt(mean(S_imp) w) [m], w the plant's rate scale.
    state : ndarray (6,)
        State scale d [m, m/s] (positions ell, velocities ell w): x = diag(d) x~.
    force_N : float
        Force unit u0 = m ell w^2 [N].
    """

    length_m: float
    state: np.ndarray
    force_N: float


@dataclass(frozen=True, eq=False)
class SampledLabPlant:
    """Exact zero-order-hold discretization of the lab-frame linear plant (module docstring).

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
    V_d : ndarray (3, 3) or None
        Measurement-noise covariance diag(S_imp) fs [m^2] (None: no detection given).
    sample_rate_hz : float
        fs [Hz].
    thetas_rad : ndarray (n,)
        theta_k of the stored samples [rad].
    k0 : int
        Index of the first stored sample (the stored samples are k0 .. k0 + n - 1, t_k = k / fs).
    theta0_rad : float
        Saddle angle at t = 0 [rad].
    omega_rad_s : float or None
        The constant rotation rate Omega [rad/s]; None for a time-varying Omega(t).
    equilibrium_m : ndarray (3,)
        Lab position of the equilibrium (0, 0, z_eq) [m]; the state is relative to it.
    mass_kg : float
        Particle mass [kg].
    force_psd_N2_s : ndarray (3,)
        Two-sided white force PSD per lab axis [N^2 s].
    imprecision_psd_m2_s : ndarray (3,) or None
        Two-sided imprecision PSD per lab axis [m^2 s].
    rate_scale_rad_s : float
        Rate w [rad/s] of the scaled units (Omega for constant plants).
    periodic_samples : int or None
        N if Omega is constant and pi fs / Omega is an integer N (within
        :data:`COMMENSURATE_RTOL`), else None.
    rotating : RotatingFrameSampler or None
        The theta-independent part of a constant-Omega plant (None for a protocol).
    units : dict
        Units of the fields.
    """

    A_d: np.ndarray
    B_d: np.ndarray
    W_d: np.ndarray
    C_d: np.ndarray
    V_d: np.ndarray | None
    sample_rate_hz: float
    thetas_rad: np.ndarray
    k0: int
    theta0_rad: float
    omega_rad_s: float | None
    equilibrium_m: np.ndarray
    mass_kg: float
    force_psd_N2_s: np.ndarray
    imprecision_psd_m2_s: np.ndarray | None
    rate_scale_rad_s: float
    periodic_samples: int | None = None
    rotating: RotatingFrameSampler | None = field(default=None, repr=False)
    units: dict = field(default_factory=lambda: {
        "state": "m, m, m, m/s, m/s, m/s (lab, relative to the equilibrium)", "input": "N (lab)",
        "measurement": "m (lab)", "sample_rate_hz": "Hz", "omega_rad_s": "rad/s",
        "theta": "rad", "A_rot": "1/s, 1/s^2", "B_rot": "1/kg", "force_psd_N2_s": "N^2 s",
        "imprecision_psd_m2_s": "m^2 s", "V_d": "m^2"}, repr=False)

    @property
    def n_samples(self) -> int:
        """Number of stored samples."""
        return int(self.A_d.shape[0])

    @property
    def sample_period_s(self) -> float:
        """h = 1 / fs [s]."""
        return 1.0 / self.sample_rate_hz

    @property
    def times_s(self) -> np.ndarray:
        """Sample times t_k = k h of the stored samples [s]."""
        return (self.k0 + np.arange(self.n_samples)) * self.sample_period_s

    @property
    def A_rot(self) -> np.ndarray:
        """Rotating-frame A' (6, 6) [1/s, 1/s^2] of a constant-Omega plant."""
        return self._constant("A_rot").a_rot

    @property
    def B_rot(self) -> np.ndarray:
        """Rotating-frame force input B_f (6, 3) [1/kg] of a constant-Omega plant."""
        return self._constant("B_rot").b_rot

    @property
    def rigidity_defect(self) -> float:
        """max over check angles of ||A_lab(theta) - (T A' T^-1 + dT/dt T^-1)|| / ||A_lab||."""
        return self._constant("rigidity_defect").rigidity_defect

    def _constant(self, what: str) -> RotatingFrameSampler:
        if self.rotating is None:
            raise ConfigError(f"{what}: the plant has a time-varying Omega; only constant-Omega plants "
                              "(discretize_lab_plant) have it")
        return self.rotating

    def scales(self) -> PlantScales:
        """Natural units: ell = sqrt(mean S_imp w), d = (ell, ell w), u0 = m ell w^2."""
        if self.imprecision_psd_m2_s is None:
            raise ConfigError("scales: the plant has no imprecision PSD (no detection section)")
        rate = self.rate_scale_rad_s
        ell = float(np.sqrt(np.mean(self.imprecision_psd_m2_s) * rate))
        return PlantScales(length_m=ell, state=state_scale(ell, rate),
                           force_N=self.mass_kg * ell * rate**2)

    def frames(self, k) -> np.ndarray:
        """T(theta_k) (n, 6, 6) of sample indices k (constant-Omega plants, any integers)."""
        ks = np.atleast_1d(np.asarray(k, dtype=np.int64))
        if self.omega_rad_s is None:
            raise ConfigError("frames: the plant has a time-varying Omega; only constant-Omega plants "
                              "(discretize_lab_plant) have it")
        omega = self.omega_rad_s
        return frame_transform(self.theta0_rad + omega * ks / self.sample_rate_hz, omega)

    def span(self, k0: int, n_samples: int) -> SampledLabPlant:
        """The same constant-Omega plant over samples k0 .. k0 + n_samples - 1 (any integers)."""
        if self.rotating is None and self.omega_rad_s is not None and self.periodic_samples \
                and self.n_samples >= self.periodic_samples:  # a periodic plant without a sampler
            ks = int(k0) + np.arange(int(n_samples))
            idx = (ks - self.k0) % self.periodic_samples
            return replace(self, A_d=self.A_d[idx], B_d=self.B_d[idx], W_d=self.W_d[idx],
                           thetas_rad=self.theta0_rad + self.omega_rad_s * ks / self.sample_rate_hz,
                           k0=int(k0))
        sampler = self._constant("span")
        ks = int(k0) + np.arange(int(n_samples))
        thetas = self.theta0_rad + sampler.omega * ks / self.sample_rate_hz
        mats = sampler.lab_matrices(thetas)
        return replace(self, A_d=mats.A_d, B_d=mats.B_d, W_d=mats.W_d, thetas_rad=thetas, k0=int(k0))

    def window(self, start: int, stop: int) -> SampledLabPlant:
        """The stored samples ``start .. stop - 1`` (positions in the stored arrays)."""
        sl = slice(int(start), int(stop))
        return replace(self, A_d=self.A_d[sl], B_d=self.B_d[sl], W_d=self.W_d[sl],
                       thetas_rad=self.thetas_rad[sl], k0=self.k0 + int(start))


def measurement_noise_covariance(imprecision_psd_m2_s, sample_rate_hz: float) -> np.ndarray:
    """V_d = diag(S_imp) fs (3, 3) [m^2]: the white imprecision of two-sided PSD S_imp [m^2 s] per
    lab axis averaged over one sample, as the simulator draws it."""
    psd = np.broadcast_to(np.asarray(imprecision_psd_m2_s, float), (3,))
    if np.any(~(psd > 0)):
        raise ConfigError(f"measurement_psd: got {psd.tolist()!r}, expected positive PSDs [m^2 s]")
    return np.diag(psd) * float(sample_rate_hz)


def commensurate_sample_rates(omega_rad_s: float, sample_rate_hz: float, *, count: int = 2
                              ) -> list[float]:
    """Sample rates [Hz] nearest to ``sample_rate_hz`` with pi/Omega an integer number of samples.

    fs_N = N Omega / pi for the ``count`` integers N nearest to pi fs / Omega (sorted by distance);
    ``omega_rad_s`` [rad/s].
    """
    ratio = math.pi * sample_rate_hz / omega_rad_s
    lo = max(1, math.floor(ratio))
    cands = sorted({n for n in range(lo - count, lo + count + 2) if n >= 1},
                   key=lambda n: abs(n - ratio))[:count]
    return [n * omega_rad_s / math.pi for n in cands]


def check_sampled_design(omega_rad_s, sample_rate_hz, theta0_rad,
                         delay_samples) -> tuple[float, float, float]:
    """The arguments of a sampled design checked: ``(omega_rad_s, sample_rate_hz, theta0_rad)`` as floats.

    Raises
    ------
    ConfigError
        ``omega_rad_s`` [rad/s] or ``sample_rate_hz`` [Hz] not a finite number > 0, more than
        :data:`MAX_HALF_TURN_SAMPLES` samples per half-turn pi/Omega, ``theta0_rad`` [rad] not a
        finite number, or ``delay_samples`` not 0 or 1.
    """
    omega = positive_number("omega_rad_s", omega_rad_s, unit="rad/s")
    fs = positive_number("sample_rate_hz", sample_rate_hz, unit="Hz")
    samples = math.pi * fs / omega
    if not samples <= MAX_HALF_TURN_SAMPLES:
        raise ConfigError(f"sample_rate_hz: got {fs:.6g} Hz, {samples:.3g} samples per half-turn pi/Omega at "
                          f"omega_rad_s = {omega:.6g} rad/s; expected at most {MAX_HALF_TURN_SAMPLES}")
    theta0 = finite_number("theta0_rad", theta0_rad, unit="rad")
    if isinstance(delay_samples, bool | np.bool_) or delay_samples not in (0, 1):
        raise ConfigError(f"delay_samples: got {show_value(delay_samples)}, expected 0 or 1")
    return omega, fs, theta0


def commensurate_period(omega_rad_s: float, sample_rate_hz: float) -> int | None:
    """N if the half-turn pi/Omega is N samples at fs (within :data:`COMMENSURATE_RTOL`), else None.

    ``omega_rad_s`` [rad/s], ``sample_rate_hz`` [Hz].
    """
    ratio = math.pi * float(sample_rate_hz) / float(omega_rad_s)
    n = max(1, round(ratio))
    return n if abs(ratio - n) <= COMMENSURATE_RTOL * ratio else None


def discretize_lab_plant(model, omega_rad_s: float, sample_rate_hz: float, *,
                         n_samples: int | None = None, theta0_rad: float = 0.0,
                         k0: int = 0) -> SampledLabPlant:
    """Exact ZOH discretization of the lab-frame linear plant about the equilibrium, constant Omega.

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
    period = commensurate_period(omega, fs)
    if n_samples is None:
        if period is None:
            raise ConfigError(f"n_samples: pi fs / Omega = {math.pi * fs / omega:.9g} is not an "
                              "integer, so the sampled plant is not periodic; give n_samples")
        n_samples = period
    if int(n_samples) < 1:
        raise ConfigError(f"n_samples must be at least 1, got {n_samples!r}")
    s_imp = model.imprecision_psd_two_sided.copy()
    s_force = model.force_psd_two_sided.copy()
    eq = np.asarray(model.equilibrium_state, float)
    b_lab = np.asarray(model.symbolic.lab_jacobians(eq, theta0_rad)[1])

    def lab_jacobian(theta):
        return np.asarray(model.symbolic.lab_jacobians(eq, theta)[0])

    if not model.rigid:
        return _shape_changing_plant(model, omega, fs, int(k0), int(n_samples), float(theta0_rad),
                                     b_lab, s_force, s_imp, period)
    a_rot, b_rot, defect = _rotating_model(lab_jacobian, b_lab, float(theta0_rad), omega)
    sampler = RotatingFrameSampler(a_rot, b_rot, s_force, omega, 1.0 / fs, mass_kg=model.mass_kg,
                                   rigidity_defect=defect)
    base = SampledLabPlant(
        A_d=np.empty((0, 6, 6)), B_d=np.empty((0, 6, 3)), W_d=np.empty((0, 6, 6)),
        C_d=lab_measurement_matrix(), V_d=measurement_noise_covariance(s_imp, fs),
        sample_rate_hz=fs, thetas_rad=np.empty(0), k0=int(k0), theta0_rad=float(theta0_rad),
        omega_rad_s=omega, equilibrium_m=eq[:3].copy(), mass_kg=float(model.mass_kg),
        force_psd_N2_s=s_force, imprecision_psd_m2_s=s_imp, rate_scale_rad_s=omega,
        periodic_samples=period, rotating=sampler)
    return base.span(int(k0), int(n_samples))


#: Pieces per sample of the plant of a focus that changes shape as it turns (measured relative
#: change of A_d, B_d, W_d against 4x more pieces: 2.1e-7 for the x-polarised unclipped paper beam at
#: 1.5 Omega_c and 10 MHz; tests/test_vectorial_control.py).
SHAPE_CHANGING_SUBSTEPS = 256


def _shape_changing_plant(model, omega: float, fs: float, k0: int, n_samples: int, theta0: float,
                          b_lab, s_force, s_imp, period) -> SampledLabPlant:
    """The sampled plant of a focus that changes shape as it turns (a linearly polarised vectorial one).

    Its lab Jacobian J(theta) is periodic but not a rotated constant, so there is no exact
    rotating-frame route: each sample composes :data:`SHAPE_CHANGING_SUBSTEPS` exact exponentials
    with J frozen at the pieces' midpoints (the route of :func:`sampled_lab_plant` for a varying
    Omega), from the same Fourier series of J as the Floquet analysis
    (:func:`~saddlectl.linear.lab.linearization`). Constant Omega, no rotating sampler:
    the plant has no constant rotating-frame model (LTI designs refuse it), but it is periodic.
    """
    series = linearization(model).series(0.0)
    noise = np.zeros((6, 6))
    noise[3:, 3:] = np.diag(s_force) / model.mass_kg**2
    h = 1.0 / fs
    starts = (k0 + np.arange(n_samples)) * h
    a_d, b_d, w_d = _midpoint_pieces(series, np.asarray(b_lab, float), noise, float(model.mass_kg),
                                     lambda t: theta0 + omega * t, starts, h,
                                     SHAPE_CHANGING_SUBSTEPS, omega)
    eq = np.asarray(model.equilibrium_state, float)
    return SampledLabPlant(
        A_d=a_d, B_d=b_d, W_d=w_d, C_d=lab_measurement_matrix(),
        V_d=measurement_noise_covariance(s_imp, fs), sample_rate_hz=fs,
        thetas_rad=theta0 + omega * starts, k0=k0, theta0_rad=theta0, omega_rad_s=omega,
        equilibrium_m=eq[:3].copy(), mass_kg=float(model.mass_kg), force_psd_N2_s=s_force,
        imprecision_psd_m2_s=s_imp, rate_scale_rad_s=omega, periodic_samples=period)


# ------------------------------------------------------------------------------------------------
# Omega(t) from a drive
# ------------------------------------------------------------------------------------------------


def _constant_omega_samples(drive: Drive, starts: np.ndarray, h: float) -> np.ndarray:
    """True for the samples [t, t + h] over which Omega(t) is constant.

    Every sample of a constant drive; for a piecewise-linear one, those with equal rates at both
    ends and at every knot inside; none of a modulated or callable drive.
    """
    if drive.kind == "constant":
        return np.ones(starts.size, bool)
    if drive.kind != "piecewise_linear":
        return np.zeros(starts.size, bool)
    w0, w1 = drive.omega(starts), drive.omega(starts + h)
    const = w0 == w1
    knots = np.asarray(drive.knot_times_s, float)
    first = np.searchsorted(knots, starts, side="right")
    last = np.searchsorted(knots, starts + h, side="left")
    for k in np.flatnonzero(const & (last > first)):
        const[k] = bool(np.all(drive.omega(knots[first[k]:last[k]]) == w0[k]))
    return const


def _midpoint_pieces(jacobian: Callable, input_matrix, noise, mass_kg: float, theta: Callable,
                     starts: np.ndarray, h: float, substeps: int, w: float):
    """(A_d, B_d, W_d) of the samples starting at ``starts`` by composing ``substeps`` exact
    exponentials with the lab Jacobian ``jacobian(theta)`` frozen at each piece's midpoint angle
    ``theta(t)``; force input ``input_matrix`` [1/kg], noise intensity ``noise`` [SI]."""
    n = starts.size
    d = np.array([1.0, 1.0, 1.0, w, w, w])  # state unit: 1 m, w m/s
    u0 = mass_kg * w**2  # force unit: 1 m at the time unit 1/w
    mids = starts[:, None] + (np.arange(substeps) + 0.5)[None, :] * (h / substeps)
    jac = jacobian(theta(mids)).reshape(-1, 6, 6) * (1.0 / d)[:, None] * d[None, :] / w
    b_s = input_matrix * (1.0 / d)[:, None] * (u0 / w)
    q_s = noise / np.outer(d, d) / w
    q_norm = float(np.max(np.abs(q_s))) or 1.0
    tau = w * h / substeps
    hold = van_loan(jac, b_s, tau)
    noise_blocks = van_loan(-jac, q_s / q_norm, tau, s=np.swapaxes(jac, 1, 2))
    phi = hold.exponential.reshape(n, substeps, 6, 6)
    gamma = hold.integral.reshape(n, substeps, 6, 3)
    noise = (phi.reshape(-1, 6, 6) @ noise_blocks.integral).reshape(n, substeps, 6, 6) * q_norm
    a_tot, b_tot, q_tot = phi[:, 0], gamma[:, 0], noise[:, 0]
    for j in range(1, substeps):
        a_tot = phi[:, j] @ a_tot
        b_tot = phi[:, j] @ b_tot + gamma[:, j]
        q_tot = phi[:, j] @ q_tot @ np.swapaxes(phi[:, j], 1, 2) + noise[:, j]
    return (a_tot * d[None, :, None] / d[None, None, :], b_tot * d[None, :, None] / u0,
            symmetrize(q_tot) * np.outer(d, d)[None])


def sampled_lab_plant(lgm, drive: Drive, sample_rate_hz: float, n_samples: int, *, substeps: int = 8,
                      measurement_psd=None, exact_constant_omega: bool = True) -> SampledLabPlant:
    """Discretise ds = J(theta(t)) s dt + B F dt + dW over the samples [k h, (k + 1) h] of a drive.

    On samples over which Omega is constant (no knot with another value inside) the plant is the
    exact rotating-frame one of :func:`discretize_lab_plant`. Elsewhere each sample is split into
    ``substeps`` pieces; on each, J is frozen at the angle of the piece's midpoint and the state
    transition, force response and noise covariance are exact (:func:`van_loan` blocks
    [[J, B], [0, 0]] and [[-J, Q], [0, J']], batched over all pieces, in units of 1/w and w-scaled
    velocities); the pieces are then composed. The error is second order in h / substeps (see
    ``tests/test_mpc.py``).

    Parameters
    ----------
    lgm : LinearGaussianModel
        The lab-frame linear model (:class:`saddlectl.linear.gaussian.LinearGaussianModel`:
        J(theta) [1/s, 1/s^2], B [1/kg], Q [m^2/s^3]).
    drive : Drive
        Omega(t) [rad/s] and its exact theta(t) [rad] (:class:`saddlectl.drive.Drive`; for a
        protocol, its ``drive``: beyond the last knot Omega keeps its last value). Its power factor
        is not applied (the light is on throughout).
    sample_rate_hz : float
        fs = 1/h [Hz].
    n_samples : int
        Number of samples n (from t = 0).
    substeps : int
        Pieces per sample where Omega varies.
    measurement_psd : array_like (3,), optional
        Two-sided imprecision PSD per lab axis [m^2 s] of V_d (default: the model's detection; V_d
        is None if the setup has none).
    exact_constant_omega : bool
        Use the exact rotating-frame route on constant-Omega samples (False: substeps everywhere).

    Returns
    -------
    SampledLabPlant
        ``omega_rad_s`` None, ``rate_scale_rad_s`` the trap's rate scale w.

    Raises
    ------
    ConfigError
        ``drive`` not a :class:`~saddlectl.drive.Drive`, a non-positive sample rate, fewer than
        one sample or substep.
    """
    if not isinstance(drive, Drive):
        raise ConfigError(f"drive: got a {type(drive).__name__}, expected a saddlectl.drive.Drive "
                          "(for a Protocol, pass protocol.drive)")
    if not sample_rate_hz > 0 or not math.isfinite(sample_rate_hz):
        raise ConfigError(f"sample_rate_hz: got {sample_rate_hz!r}, expected a positive rate")
    if n_samples < 1 or substeps < 1:
        raise ConfigError(f"sampled plant: n_samples and substeps must be >= 1, got {n_samples!r}, "
                          f"{substeps!r}")
    fs = float(sample_rate_hz)
    h = 1.0 / fs
    w = float(lgm.series.rate_scale_rad_s)
    times = np.arange(n_samples) * h
    a_d, b_d, w_d = np.empty((n_samples, 6, 6)), np.empty((n_samples, 6, 3)), np.empty((n_samples, 6, 6))
    const = (_constant_omega_samples(drive, times, h) if exact_constant_omega
             else np.zeros(n_samples, bool))
    varying = ~const
    if np.any(varying):
        a_d[varying], b_d[varying], w_d[varying] = _midpoint_pieces(
            lgm.A, lgm.input_matrix, lgm.noise, lgm.mass_kg, drive.theta, times[varying], h,
            int(substeps), w)
    omegas = drive.omega(times)
    thetas = drive.theta(times)

    def lab_jacobian(theta):
        return lgm.A(np.asarray(theta, float))

    for omega in np.unique(omegas[const]):
        sel = const & (omegas == omega)
        theta_ref = float(thetas[sel][0])
        a_rot, b_rot, defect = _rotating_model(lab_jacobian, lgm.input_matrix, theta_ref, float(omega))
        sampler = RotatingFrameSampler(a_rot, b_rot, lgm.force_psd, float(omega), h,
                                       mass_kg=lgm.mass_kg, rate_scale_rad_s=w,
                                       rigidity_defect=defect)
        mats = sampler.lab_matrices(thetas[sel])
        a_d[sel], b_d[sel], w_d[sel] = mats.A_d, mats.B_d, mats.W_d
    if measurement_psd is not None:
        s_imp = np.broadcast_to(np.asarray(measurement_psd, float), (3,)).copy()
    elif lgm.model.setup.detection is not None:
        s_imp = lgm.model.imprecision_psd_two_sided.copy()
    else:
        s_imp = None
    return SampledLabPlant(
        A_d=a_d, B_d=b_d, W_d=w_d, C_d=lab_measurement_matrix(),
        V_d=None if s_imp is None else measurement_noise_covariance(s_imp, fs),
        sample_rate_hz=fs, thetas_rad=thetas, k0=0, theta0_rad=float(drive.theta(0.0)),
        omega_rad_s=None, equilibrium_m=np.asarray(lgm.equilibrium[:3], float).copy(),
        mass_kg=float(lgm.mass_kg), force_psd_N2_s=np.asarray(lgm.force_psd, float).copy(),
        imprecision_psd_m2_s=s_imp, rate_scale_rad_s=w)
