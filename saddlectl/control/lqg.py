"""Lab-frame detection and actuation seen from the rotating frame, and the LTI LQG design.

Detectors measure lab-frame positions, y = C x_lab + m with white imprecision noise of two-sided
PSD M = diag(S_imp) (from the detection efficiencies,
:attr:`saddlectl.model.TrapModel.imprecision_psd_two_sided`);
electrodes apply lab-frame forces. With x_lab = T(theta) x' (T = [[R, 0], [dR/dt, R]]) the
rotating-frame model is

    dx'/dt = A' x' + B'(theta) u + w',    y'(t) = R(theta)^T y = C'(theta) x' + R^T m,

C'(theta) = R^T C T(theta) and B'(theta) = B_f R(theta)^T G, B_f the force-input matrix of the
rotating-frame linearization (from the symbolic model) and G the electrode gains. With isotropic
transverse detection and actuation, C' = [I 0], R^T M R = M and the problem is time invariant:
:func:`design_lti_lqg` solves it with the algebraic Riccati equations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg

from saddlectl.checks import count, finite_array, finite_number, positive_number
from saddlectl.control.kalman import KalmanFilter
from saddlectl.errors import ConfigError, SolverError, SolverStatus
from saddlectl.frames import frame_transform, rotation
from saddlectl.linalg.lyapunov import stationary_covariance
from saddlectl.linalg.van_loan import van_loan
from saddlectl.symbolic.casadi_model import lab_measurement_matrix

#: most particles a :class:`RotatingLqgController` estimates (6 floats each)
MAX_CONTROLLED_PARTICLES = 10**8

__all__ = [
    "LqgDesign",
    "RotatingLqgController",
    "ScheduledLqgController",
    "check_stages",
    "closed_loop_transient",
    "design_lti_lqg",
    "energy_weights",
    "rotating_input_matrix",
    "rotating_measurement_matrix",
    "rotating_measurement_noise",
    "rotation_averaged",
    "schedule_start",
]


def rotating_measurement_matrix(theta_rad: float, omega_rad_s: float, *,
                                calibration=(1.0, 1.0, 1.0)) -> np.ndarray:
    """C'(theta) = R(theta)^T C T(theta) (3 x 6) for detectors with calibration factors C = diag(c) [I 0].

    ``y' = R^T y`` is the measurement expressed along the rotating axes.
    """
    c_lab = np.diag(np.asarray(calibration, float)) @ lab_measurement_matrix()
    return rotation(theta_rad).T @ c_lab @ frame_transform(theta_rad, omega_rad_s)


def rotating_input_matrix(model, theta_rad: float, *, gains=(1.0, 1.0, 1.0)) -> np.ndarray:
    """B'(theta) = B_f R(theta)^T G (6 x 3): lab-frame electrode commands acting on x'."""
    _, b_force = model.rotating_frame_matrices(0.0)
    return b_force @ rotation(theta_rad).T @ np.diag(np.asarray(gains, float))


def rotating_measurement_noise(theta_rad: float, lab_psd) -> np.ndarray:
    """R^T M R: two-sided PSD matrix [m^2 s] of the measurement noise along the rotating axes."""
    rot = rotation(theta_rad)
    return rot.T @ np.diag(np.asarray(lab_psd, float)) @ rot


@dataclass(frozen=True)
class LqgDesign:
    """An LTI LQG design in the rotating frame (state x' = [x', y', z', vx', vy', vz'] about z_eq).

    Attributes
    ----------
    omega_rad_s : float
        Rotation rate Omega [rad/s] the design is for.
    A, B, C : ndarray
        Rotating-frame model (6x6 [1/s, 1/s^2]; 6x3 [1/kg], input = force along x', y', z' [N];
        3x6).
    W, V : ndarray
        Process-noise intensity B S_F B' [m^2/s^3 per ...] and measurement-noise PSD [m^2 s]
        of the plant (the filter is designed for ``filter_noise_factor * W``).
    Q, R : ndarray
        State and input weights of the cost integral of x'Qx + u'Ru.
    K : ndarray (3, 6)
        State-feedback gain, u = -K x_hat [N per state unit].
    L : ndarray (6, 3)
        Kalman–Bucy gain [1/s, 1/s^2].
    X, P : ndarray (6, 6)
        Control and filter Riccati solutions.
    filter_noise_factor : float
        The Kalman–Bucy gain L is the optimal one for the process noise ``filter_noise_factor * W``
        [1] (1: the optimal filter; > 1: a faster filter that trusts the measurement more, for a
        large initial estimation error); :meth:`closed_loop_covariance` uses the true W.
    """

    omega_rad_s: float
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    W: np.ndarray
    V: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    K: np.ndarray
    L: np.ndarray
    X: np.ndarray
    P: np.ndarray
    filter_noise_factor: float = 1.0

    def closed_loop_matrix(self) -> np.ndarray:
        """(12 x 12) matrix of [x'; x_hat'] with u = -K x_hat and the Kalman–Bucy filter."""
        a, b, c, k, ell = self.A, self.B, self.C, self.K, self.L
        return np.block([[a, -b @ k], [ell @ c, a - b @ k - ell @ c]])

    def closed_loop_covariance(self) -> np.ndarray:
        """Stationary covariance (12 x 12) of [x'; x_hat'] (Lyapunov equation)."""
        n = self.A.shape[0]
        noise = np.zeros((2 * n, 2 * n))
        noise[:n, :n] = self.W
        noise[n:, n:] = self.L @ self.V @ self.L.T
        return stationary_covariance(self.closed_loop_matrix(), noise)


def energy_weights(model, omega_rad_s: float, *, position_weight: float = 1.0,
                   velocity_weight: float = 1.0) -> np.ndarray:
    """State weight Q [J/m^2, J s^2/m^2] penalising the mechanical energy scale of each axis.

    Q = diag(q_r m omega_i^2 ... , q_v m ...) / 2 with omega_i^2 = |A'[3+i, i]| (rotating-frame
    stiffness magnitudes including the centrifugal term), so both weights are in joules. For a
    focus that changes shape as it turns (a linearly polarised vectorial one, not ``model.rigid``)
    A' is averaged over 16 saddle angles of the half-turn (the orientation-averaged shape).
    """
    if model.rigid:
        a, _ = model.rotating_frame_matrices(omega_rad_s)
    else:
        a = np.mean([model.rotating_frame_matrices(omega_rad_s, theta_rad=t)[0]
                     for t in np.pi * np.arange(16) / 16], axis=0)
    stiffness = np.abs(np.diag(a[3:, :3]))
    m = model.mass_kg
    return np.diag(np.concatenate([position_weight * m * stiffness,
                                   velocity_weight * m * np.ones(3)])) / 2


def rotation_averaged(lab_diagonal) -> np.ndarray:
    """Diagonal of R(theta)^T diag(s) R(theta) averaged over a turn: ((s_x+s_y)/2, (s_x+s_y)/2, s_z)."""
    s = np.asarray(lab_diagonal, float)
    mean = 0.5 * (s[0] + s[1])
    return np.array([mean, mean, s[2]])


def design_lti_lqg(model, omega_rad_s: float, *, Q=None, R=None, input_weight=None,
                   filter_noise_factor: float = 1.0, check_isotropic: bool = False) -> LqgDesign:
    """LTI LQG in the rotating frame, with the lab-frame noise averaged over a turn.

    The lab-frame force noise (thermal + photon recoil, whose x and y strengths differ with the
    polarisation) and the detector imprecision (S_imp,i = hbar^2/(4 eta_i S_ba,i), so it differs
    between x and y even for eta_x = eta_y) become periodic in the rotating frame, R^T S R(theta).
    This design uses their average over a turn, which is exact when they are isotropic in the
    transverse plane; the periodic design treats the general case exactly.

    Parameters
    ----------
    model : TrapModel
        Setup with a ``detection`` section.
    omega_rad_s : float
        Rotation rate [rad/s].
    Q : ndarray (6, 6), optional
        State weight [J/m^2, J s^2/m^2]; default :func:`energy_weights`.
    R : ndarray (3, 3), optional
        Input weight [J/N^2]; default ``input_weight / (m Omega^2) * I``: a force F moves
        the particle by ~F/(m Omega^2), so F^2/(m Omega^2) is its energy scale.
    input_weight : float, optional
        Dimensionless factor of the default R (default 100: regulator poles below ~4e5 /s for the
        paper's feedback setup, slow against a 50 MHz sample rate; 1 gives poles at ~2.6e6 /s,
        where a sampled implementation departs from the continuous prediction by ~15 %).
    filter_noise_factor : float
        Design the Kalman–Bucy filter for ``filter_noise_factor`` times the process noise [1]
        (default 1, the optimal filter); a larger factor gives a faster, noisier filter (see
        :class:`LqgDesign`).
    check_isotropic : bool
        Raise :class:`ConfigError` unless the lab-frame noise is isotropic in x, y (the case where
        this design is exact).

    Raises
    ------
    ConfigError
        ``omega_rad_s``, ``input_weight`` or ``filter_noise_factor`` not a finite number > 0, ``Q``
        not a finite symmetric positive semidefinite (6, 6) matrix, ``R`` not a finite symmetric
        positive definite (3, 3) matrix, or (``check_isotropic``) noise that differs in x and y.
    SolverError
        A Riccati equation without a stabilising finite solution (an Omega where the plant is not
        stabilisable, weights many orders of magnitude apart).

    Notes
    -----
    Gains come from :func:`scipy.linalg.solve_continuous_are` (control: A, B, Q, R; filter by
    duality: A', C', W, V).
    """
    omega_rad_s = positive_number("omega_rad_s", omega_rad_s, unit="rad/s")
    filter_noise_factor = positive_number("filter_noise_factor", filter_noise_factor)
    factor = 100.0 if input_weight is None else positive_number("input_weight", input_weight)
    q_given = None if Q is None else _weight("Q", Q, 6, definite=False)
    r_given = None if R is None else _weight("R", R, 3, definite=True)
    s_imp_lab = model.imprecision_psd_two_sided
    s_force_lab = model.force_psd_two_sided
    if check_isotropic and not (np.isclose(s_imp_lab[0], s_imp_lab[1], rtol=1e-9, atol=0.0)
                                and np.isclose(s_force_lab[0], s_force_lab[1], rtol=1e-9, atol=0.0)):
        raise ConfigError("detection: the lab-frame noise differs between x and y, so the "
                          "rotating-frame problem is periodic; use the periodic design")
    s_imp = rotation_averaged(s_imp_lab)
    a, b = model.rotating_frame_matrices(omega_rad_s)
    c = rotating_measurement_matrix(0.0, omega_rad_s)
    w = b @ np.diag(rotation_averaged(s_force_lab)) @ b.T
    v = np.diag(s_imp)
    q = energy_weights(model, omega_rad_s) if q_given is None else q_given
    r = factor * np.eye(3) / (model.mass_kg * omega_rad_s**2) if r_given is None else r_given
    # SI numbers span ~40 decades (positions ~1e-11 m, V ~ 1e-27 m^2 s, forces ~1e-18 N): solve
    # both Riccati equations in units of length ell = sqrt(S_imp Omega), time 1/Omega and force
    # m ell Omega^2, where every matrix is O(1), then transform back (see _nondimensional_care)
    ell_m = float(np.sqrt(np.mean(s_imp) * omega_rad_s))
    d = np.diag([ell_m] * 3 + [ell_m * omega_rad_s] * 3)
    u0 = model.mass_kg * ell_m * omega_rad_s**2
    x = _nondimensional_care(a, b, q, r, d, omega_rad_s, u0)
    k = np.linalg.solve(r, b.T @ x)
    # filter by duality: A -> A', B -> C' (output scale ell), Q -> W, R -> V
    p = _nondimensional_care(a.T, c.T, filter_noise_factor * w, v, np.linalg.inv(d), omega_rad_s,
                             1.0 / ell_m)
    ell = p @ c.T @ np.linalg.inv(v)
    return LqgDesign(omega_rad_s, a, b, c, w, v, q, r, k, ell, x, p, float(filter_noise_factor))


def _weight(name: str, value, size: int, *, definite: bool) -> np.ndarray:
    """A cost weight: finite, (size, size), symmetric and positive (semi)definite."""
    w = finite_array(name, value, shape=(size, size))
    scale = float(np.max(np.abs(w)))
    if not np.allclose(w, w.T, rtol=0.0, atol=1e-12 * scale):
        raise ConfigError(f"{name}: expected a symmetric matrix, got one with |{name} - {name}'| up "
                          f"to {float(np.max(np.abs(w - w.T))):.3g}")
    low = float(np.linalg.eigvalsh(0.5 * (w + w.T)).min()) if scale > 0 else 0.0
    # eigenvalues are exact to ~n eps ||W||: below that a semidefinite weight may look negative
    if (low <= 0 if definite else low < -size * np.finfo(float).eps * scale) or scale == 0:
        raise ConfigError(f"{name}: expected a positive {'' if definite else 'semi'}definite "
                          f"weight, got smallest eigenvalue {low:.3g}"
                          + (" (the input weight must be > 0)" if definite else ""))
    return w


def _nondimensional_care(a, b, q, r, d, rate, u0):
    """Stabilising X of A'X + XA - X B R^-1 B' X + Q = 0, solved in scaled units.

    With x = D x~, t = tau / rate and u = u0 u~ the equation becomes the same CARE for
    A~ = D^-1 A D / rate, B~ = D^-1 B u0 / rate, Q~ = D Q D / rate, R~ = u0^2 R / rate, whose
    solution gives X = D^-1 X~ D^-1 (the value x'Xx is unit-free in time); Q~ and R~ are further
    divided by ||Q~|| (which leaves the gain unchanged). For the dual (filter) equation pass D^-1
    and 1/(output scale).
    """
    d_inv = np.linalg.inv(d)
    q_s, r_s = d @ q @ d / rate, u0**2 * r / rate
    cost = np.linalg.norm(q_s, 2)  # the cost's overall scale does not change the gain
    try:
        x_scaled = linalg.solve_continuous_are(d_inv @ a @ d / rate, d_inv @ b * (u0 / rate),
                                               q_s / cost, r_s / cost)
    except (np.linalg.LinAlgError, ValueError) as exc:  # scipy's "no stabilising solution" forms
        raise SolverError(f"LQG design: the Riccati equation has no stabilising solution ({exc})",
                          status=SolverStatus.ILL_POSED) from None
    x = cost * (d_inv @ x_scaled @ d_inv)
    if not np.all(np.isfinite(x)):
        raise SolverError("LQG design: the Riccati solution is not finite (weights too far apart)",
                          status=SolverStatus.NONFINITE)
    return x


class RotatingLqgController:
    """Sampled implementation of an LTI rotating-frame LQG for the simulator's controller protocol.

    At each sample k (period h = 1/fs): u' = -K x_hat(t_k) is returned as the lab force
    R(theta_k + Omega h / 2) u', then with y' = R(theta_k)^T (y - r_eq) the Kalman–Bucy filter is
    advanced to t_k + h by the exact discretization of dx_hat/dt = (A - L C) x_hat + L y' + B u'
    (y' and u' held over the sample): x_hat_{k+1} = Phi x_hat_k + Gamma_y y'_k + Gamma_u u'_k
    (zero-order hold, :func:`saddlectl.linalg.van_loan.van_loan`). This is the discrete
    :class:`~saddlectl.control.kalman.KalmanFilter` in predictor form,
    x_hat_{k+1} = A_f x_hat_k + Gamma_u u'_k + Gamma_y (y'_k - C x_hat_k), with the predictor gain
    Gamma_y and the transition A_f = Phi + Gamma_y C (= e^{A h} + O(h^2)).

    Parameters
    ----------
    design : LqgDesign
    sample_rate_hz : float
        fs [Hz].
    equilibrium_m : sequence of 3 floats
        Lab position the state is measured from (0, 0, z_eq) [m].
    n_particles : int
    theta0_rad : float
        Saddle angle at t = 0 [rad] (theta = theta0 + Omega t).
    feedback_on_s : float
        Time [s] from which the force is applied; before it the filter runs with u = 0.

    Raises
    ------
    ConfigError
        ``sample_rate_hz`` not a finite number > 0, ``feedback_on_s`` not one >= 0, ``theta0_rad``
        not finite, ``equilibrium_m`` not 3 finite numbers, ``n_particles`` not an integer in
        [1, :data:`MAX_CONTROLLED_PARTICLES`].

    Attributes
    ----------
    estimator : KalmanFilter
        Estimates of the rotating-frame state [m, m/s] (gain form).
    """

    def __init__(self, design: LqgDesign, sample_rate_hz: float, equilibrium_m, n_particles: int, *,
                 theta0_rad: float = 0.0, feedback_on_s: float = 0.0):
        self.design = design
        self.feedback_on_s = positive_number("feedback_on_s", feedback_on_s, unit="s", allow_zero=True)
        self.dt = 1.0 / positive_number("sample_rate_hz", sample_rate_hz, unit="Hz")
        self.equilibrium = finite_array("equilibrium_m", equilibrium_m, shape=(3,), unit="m")
        self.theta0 = finite_number("theta0_rad", theta0_rad, unit="rad")
        self.n_particles = count("n_particles", n_particles, minimum=1)
        if self.n_particles > MAX_CONTROLLED_PARTICLES:
            raise ConfigError(f"n_particles: got {self.n_particles}, expected at most "
                              f"{MAX_CONTROLLED_PARTICLES} (one state estimate each)")
        # exponential in Omega-scaled velocity units, inputs normalised per column (exact rescaling)
        d = np.array([1.0] * 3 + [design.omega_rad_s] * 3)
        inputs = np.hstack([design.L, design.B]) / d[:, None]
        col = np.max(np.abs(inputs), axis=0)
        col = np.where(col > 0, col, 1.0)
        hold = van_loan((design.A - design.L @ design.C) / d[:, None] * d[None, :], inputs / col,
                        self.dt)
        phi = hold.exponential * d[:, None] / d[None, :]
        gamma = hold.integral * col * d[:, None]
        self._gamma_y, self._gamma_u = gamma[:, :3], gamma[:, 3:]
        self._transition = phi + self._gamma_y @ design.C
        self.estimator = KalmanFilter(design.C, n_particles)
        self.reset()

    @property
    def x_hat(self) -> np.ndarray:
        """Current estimates (n_particles, 6) [m, m/s] (rotating frame)."""
        return self.estimator.x_hat

    @property
    def filter_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A_f, Gamma_y, Gamma_u) of the sampled filter x_hat_{k+1} = A_f x_hat_k + Gamma_u u'_k
        + Gamma_y (y'_k - C x_hat_k): (6, 6) [1, s, 1/s], (6, 3) [1, 1/s], (6, 3) [m/N, m/(N s)]
        (copies)."""
        return self._transition.copy(), self._gamma_y.copy(), self._gamma_u.copy()

    def reset(self) -> None:
        """Zero estimates."""
        self.estimator.reset()

    def step(self, t: float, y: np.ndarray) -> np.ndarray:
        """Lab force [N] (n_particles, 3) for the measured lab positions y [m] at time t [s]."""
        theta = self.theta0 + self.design.omega_rad_s * t
        y_rot = np.nan_to_num(np.asarray(y, float) - self.equilibrium) @ rotation(theta)  # R^T y
        u = -self.x_hat @ self.design.K.T  # from the estimate at t
        if t < self.feedback_on_s:
            u = np.zeros_like(u)
        self.estimator.predict_with_innovation(self._transition, y_rot, gain=self._gamma_y,
                                               input_matrix=self._gamma_u, u=u)
        # the force is held for one sample while the frame turns by Omega dt: use the mid-sample
        # orientation (second-order accurate)
        return u @ rotation(theta + 0.5 * self.design.omega_rad_s * self.dt).T


def check_stages(stages) -> list:
    """Sorted (start [s], item) pairs with the first start at 0 and distinct starts."""
    stages = list(stages)
    if not stages:
        raise ConfigError("stages: got an empty sequence, expected at least one (start_s, design)")
    starts = [float(s) for s, _ in stages]
    if starts[0] != 0.0 or np.any(np.diff(starts) <= 0):
        raise ConfigError(f"stages: got starts {starts!r} [s], expected 0 first, then increasing")
    return stages


def schedule_start(stages, covariance0) -> tuple[list, np.ndarray]:
    """Checked stages of one plant and the (12, 12) covariance of [x'; x_hat'] at t = 0.

    Parameters
    ----------
    stages : sequence of (float, LqgDesign)
        (start [s], design) (:func:`check_stages`); the designs must share A, B, C, W, V.
    covariance0 : ndarray (6, 6) or (12, 12)
        Of x' alone (the estimate then starts at zero) or of [x'; x_hat'] [m^2, m^2/s, m^2/s^2].

    Raises
    ------
    ConfigError
        Bad stages, designs of different plants, a covariance of another shape.
    """
    stages = check_stages(stages)
    base = stages[0][1]
    for _, design in stages[1:]:
        if not all(np.allclose(getattr(design, k), getattr(base, k), rtol=1e-9, atol=0.0)
                   for k in ("A", "B", "C", "W", "V")):
            raise ConfigError("stages: the designs differ in the plant (A, B, C, W or V); expected "
                              "designs at one rotation rate for one setup")
    cov = np.asarray(covariance0, float)
    if cov.shape == (6, 6):
        cov = np.pad(cov, ((0, 6), (0, 6)))
    elif cov.shape != (12, 12):
        raise ConfigError(f"covariance0: expected shape (6, 6) or (12, 12), got {cov.shape}")
    return stages, cov


def closed_loop_transient(stages, covariance0, times_s) -> np.ndarray:
    """Covariance of [x'; x_hat'] under a schedule of LTI LQG designs (continuous closed loop).

    Stage i applies ``design_i`` (u = -K_i x_hat, Kalman–Bucy gain L_i) from ``start_i`` on; the
    estimate carries over when the design changes. Within a stage, with M = the design's
    :meth:`LqgDesign.closed_loop_matrix` and S its :meth:`LqgDesign.closed_loop_covariance`
    (true process noise W, filter noise L V L'), the covariance obeys dSigma/dt = M Sigma +
    Sigma M' + N, whose solution is Sigma(t) = S + e^{M t} (Sigma(0) - S) e^{M' t} (exact;
    evaluated in the eigenbasis of M, where S is -N~_ij / (lambda_i + lambda_j)).
    All designs must share the plant (A, B, C, W, V at the same Omega).

    Parameters
    ----------
    stages : sequence of (float, LqgDesign)
        (start [s], design), the first start 0 (the time ``covariance0`` refers to), increasing.
    covariance0 : ndarray (6, 6) or (12, 12)
        Rotating-frame covariance at t = 0 [m^2, m^2/s, m^2/s^2]: of x' alone (the estimate then
        starts at zero, as :class:`RotatingLqgController` after ``reset``) or of [x'; x_hat'].
    times_s : array_like
        Sorted times >= 0 [s].

    Returns
    -------
    ndarray (n_times, 12, 12)
        Symmetrised covariances [m^2, m^2/s, m^2/s^2].
    """
    stages, cov = schedule_start(stages, covariance0)
    times = np.asarray(times_s, float)
    if times.ndim != 1 or times.size == 0 or times[0] < 0 or np.any(np.diff(times) < 0):
        raise ConfigError("times_s: expected a non-empty sorted 1-D array of times >= 0 s")
    out = np.empty((times.size, 12, 12))
    bounds = [float(s) for s, _ in stages[1:]] + [np.inf]
    t0 = 0.0
    for (_, design), t1 in zip(stages, bounds, strict=True):
        values, vectors = np.linalg.eig(design.closed_loop_matrix())
        inv = np.linalg.inv(vectors)
        rate = values[:, None] + values[None, :]
        noise = np.zeros((12, 12))
        noise[:6, :6], noise[6:, 6:] = design.W, design.L @ design.V @ design.L.T
        # in the eigenbasis the Lyapunov equation is diagonal: S~_ij = -N~_ij / (l_i + l_j), and
        # the deviation from S decays as e^{(l_i + l_j) t}
        s_tilde = -(inv @ noise @ inv.T) / rate
        dev = inv @ cov @ inv.T - s_tilde

        def at(tau, dev=dev, rate=rate, vectors=vectors, s_tilde=s_tilde):
            d = s_tilde + dev * np.exp(rate * np.asarray(tau)[..., None, None])
            return (vectors @ d @ vectors.T).real

        sel = (times >= t0) & (times < t1)
        if sel.any():
            out[sel] = at(times[sel] - t0)
        if np.isfinite(t1):
            cov = at(t1 - t0)
        t0 = t1
    return 0.5 * (out + out.transpose(0, 2, 1))


class ScheduledLqgController:
    """A schedule of :class:`RotatingLqgController` stages with one estimate, for the simulator.

    Before ``on_s`` the controller returns zero force and leaves the estimate at zero; from
    ``on_s + start_i`` stage i runs (its own gains and filter discretization), starting from the
    estimate the previous stage left. All stages must use the same rotating frame (theta0, Omega)
    so the estimate means the same in each. :func:`closed_loop_transient` predicts it.

    Parameters
    ----------
    stages : sequence of (float, RotatingLqgController)
        (start after ``on_s`` [s], controller), the first start 0, increasing; each controller's
        own ``feedback_on_s`` should be 0.
    on_s : float
        Time [s] the schedule (filter and force) starts.
    """

    def __init__(self, stages, *, on_s: float):
        self.stages = check_stages(stages)
        ref = self.stages[0][1]
        for _, ctrl in self.stages[1:]:
            if ctrl.theta0 != ref.theta0 or ctrl.design.omega_rad_s != ref.design.omega_rad_s \
                    or ctrl.dt != ref.dt or ctrl.n_particles != ref.n_particles:
                raise ConfigError("stages: expected controllers with one theta0, Omega, sample rate "
                                  "and particle count")
        self.on_s = float(on_s)
        self.starts = np.array([self.on_s + float(s) for s, _ in self.stages])
        self.reset()

    @property
    def x_hat(self) -> np.ndarray:
        """Current estimates (n_particles, 6) [m, m/s] (rotating frame)."""
        return self.stages[self.active][1].x_hat

    def reset(self) -> None:
        """Zero estimates, first stage active."""
        for _, ctrl in self.stages:
            ctrl.reset()
        self.active = 0

    def step(self, t: float, y: np.ndarray) -> np.ndarray:
        """Lab force [N] (n_particles, 3) for the measured lab positions y [m] at time t [s]."""
        if t < self.on_s:
            return np.zeros((self.stages[0][1].n_particles, 3))
        # the sample at t belongs to the last stage started at or before it (half a sample of slack)
        index = int(np.searchsorted(self.starts, t + 0.5 * self.stages[0][1].dt, side="right")) - 1
        if index != self.active:
            estimate = self.x_hat.copy()
            self.active = index
            self.stages[index][1].estimator.x_hat = estimate
        return self.stages[index][1].step(t, y)
