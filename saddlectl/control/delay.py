"""Loop latency as a design input: the sampled LQG with a d-sample delay of the force.

A real ADC -> FPGA -> DAC pipeline applies the force computed from the measurement y_k only from
sample k + d on. The sampled lab-frame plant (:class:`~saddlectl.linear.sampled.SampledLabPlant`)
with that delay is the augmented plant of state xi_k = [x_k; v_{k-d}; ...; v_{k-1}] (the d commands
computed but not yet applied, a shift register of forces)::

    x_{k+1} = A_k x_k + B_k v_{k-d} + w_k,     (buffer shifts by one, v_k enters at the end)
    y_k     = C x_k + n_k,

and the LQG of that plant for the cost sum_k x_k' Q_k x_k + v_k' R v_k is, by the separation
principle (the buffered commands are known exactly to the controller), the Kalman filter of the
undelayed plant, its estimate predicted d samples ahead with the buffered commands, and the
undelayed LQR gain of the sample the command will act at::

    xhat_{k|k}   = xhat_{k|k-1} + M_k (y_k - C xhat_{k|k-1}),
    p_k          = Phi(k+d, k) xhat_{k|k} + sum_j Phi(k+d, k+j+1) B_{k+j} v_{k-d+j},
    v_k          = -K_{k+d} p_k,                       (applied during sample k + d)
    xhat_{k+1|k} = A_k xhat_{k|k} + B_k v_{k-d},

Phi(a, b) = A_{a-1} ... A_b (K_k, M_k of the delay-0 design; for d = 0 this is the filter form, for
d = 1 the predictor form of :mod:`saddlectl.control.sampled`). The controller is a periodic
linear state-space system of state s_k = [xhat_{k|k-1}; v_{k-d}; ...; v_{k-1}] (6 + 3d)::

    v_k = C_c[k] s_k + D_c[k] y_k,      s_{k+1} = A_c[k] s_k + B_c[k] y_k,

(:class:`DelayedLqgDesign`), the form the fixed-point controller and the C export execute. The
predicted closed-loop covariance of [x; s] is the stationary periodic solution of the Lyapunov
recursion of plant and controller (:func:`delay_design`); the simulator runs the same loop with
``simulate(..., delay_samples=d)`` and :class:`StateSpaceController`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from scipy import linalg

from saddlectl.checks import count
from saddlectl.control.closed_loop import ClosedLoopEnergy, closed_loop_energy
from saddlectl.errors import ConfigError, SolverError
from saddlectl.frames import inverse_frame_transform
from saddlectl.linalg.gaussian_samples import gaussian_samples
from saddlectl.linalg.symmetric import symmetrize
from saddlectl.quantum.normal_modes import normal_modes

if TYPE_CHECKING:
    from saddlectl.control.sampled import SampledLqgDesign

__all__ = [
    "ControllerStart",
    "DelayedLqgDesign",
    "StateSpaceController",
    "delay_design",
    "max_delay_samples",
]


def max_delay_samples(n_period: int) -> int:
    """Longest latency [samples] a design accepts: one half-turn pi/Omega of ``n_period`` samples."""
    return int(n_period)


class ControllerStart(NamedTuple):
    """Result of :meth:`DelayedLqgDesign.stationary_initial_states` (unpacks as a pair).

    Attributes
    ----------
    states : ndarray (n_particles, 6)
        Absolute lab states [m, m/s] (for ``simulate(initial=...)``).
    estimates : ndarray (n_particles, 6 + 3 d)
        Controller states s_0 [m, m/s, N] (estimates relative to the equilibrium; the buffered
        forces are zero, as the simulator's pending forces at the start of a run).
    """

    states: np.ndarray
    estimates: np.ndarray


@dataclass(frozen=True, eq=False)
class DelayedLqgDesign:
    """A sampled lab-frame LQG designed for ``delay_samples`` samples of loop latency.

    Attributes
    ----------
    base : SampledLqgDesign
        The delay-0 design (periodic or LTI-derived) whose K_k, M_k the controller uses.
    delay_samples : int
        Latency d [samples]: the force computed from y_k acts during samples k + d ...
    A_c, B_c, C_c, D_c : ndarray (N, n_c, n_c), (N, n_c, 3), (N, 3, n_c), (N, 3, 3)
        The controller per phase k mod N, n_c = 6 + 3 d (module docstring) [SI: m, m/s, N].
    covariance : ndarray (N, 6 + n_c, 6 + n_c)
        Predicted stationary covariance of [x_k; s_k] at the sample instants.
    closed_loop_multipliers : ndarray of complex
        Eigenvalues of the closed-loop monodromy over N samples, by decreasing modulus.
    info : dict
        ``wrap_residual`` (relative mismatch of the covariance after one period).
    """

    base: SampledLqgDesign
    delay_samples: int
    A_c: np.ndarray
    B_c: np.ndarray
    C_c: np.ndarray
    D_c: np.ndarray
    covariance: np.ndarray
    closed_loop_multipliers: np.ndarray
    info: dict = field(default_factory=dict, repr=False)

    @property
    def plant(self):
        """The sampled plant (:class:`~saddlectl.linear.sampled.SampledLabPlant`)."""
        return self.base.plant

    @property
    def kind(self) -> str:
        """The base design's kind (``"periodic"`` or ``"lti"``)."""
        return self.base.kind

    @property
    def n_gains(self) -> int:
        """Number of phases N."""
        return int(self.A_c.shape[0])

    @property
    def periodic(self) -> bool:
        """Always True (the phases repeat with period N)."""
        return True

    @property
    def n_controller_state(self) -> int:
        """Controller state dimension n_c = 6 + 3 d."""
        return int(self.A_c.shape[1])

    @property
    def state_covariance(self) -> np.ndarray:
        """Predicted (N, 6, 6) covariance of the lab state x_k [m^2, m^2/s, m^2/s^2]."""
        return self.covariance[:, :6, :6]

    def energy(self, model) -> ClosedLoopEnergy:
        """:func:`~saddlectl.control.closed_loop.closed_loop_energy` of the predicted covariance."""
        return closed_loop_energy(model, self.plant, self.state_covariance)

    def mode_occupations(self, model) -> np.ndarray:
        """Predicted occupations (3,) of the normal modes of the rotating-frame Hamiltonian [1].

        The lab covariances of the N samples are taken to the rotating frame and averaged (the
        turn average), as :func:`~saddlectl.verification.designs.simulate_designs` does.
        """
        plant = self.plant
        ks = np.arange(self.n_gains)
        t_inv = inverse_frame_transform(plant.theta0_rad + plant.omega_rad_s * ks
                                        / plant.sample_rate_hz, plant.omega_rad_s)
        rot = (t_inv @ self.state_covariance @ np.swapaxes(t_inv, 1, 2)).mean(axis=0)
        return normal_modes(model, plant.omega_rad_s).occupations(rot)

    def stationary_initial_states(self, rng: np.random.Generator, n_particles: int
                                  ) -> ControllerStart:
        """Draw plant and controller states from the predicted distribution at sample 0.

        Parameters
        ----------
        rng : numpy.random.Generator
        n_particles : int

        Returns
        -------
        ControllerStart
        """
        z = gaussian_samples(self.covariance[0][:12, :12], n_particles, seed=rng)  # [x; xhat]: empty buffer
        states = z[:, :6].copy()
        states[:, :3] += self.plant.equilibrium_m
        estimates = np.zeros((n_particles, self.n_controller_state))
        estimates[:, :6] = z[:, 6:]
        return ControllerStart(states=states, estimates=estimates)

    def make_controller(self, n_particles: int, *, initial_estimate=None) -> StateSpaceController:
        """The :class:`StateSpaceController` running this design (for ``simulate_designs``)."""
        return StateSpaceController(self, n_particles, initial_state=initial_estimate)


def _controller_matrices(base, d: int):
    """A_c, B_c, C_c, D_c (module docstring) of the delay-d controller from the delay-0 gains."""
    plant = base.plant
    n = base.n_gains
    a, b, c = plant.A_d, plant.B_d, plant.C_d
    k_g, m_g = base.K, base.M
    nc = 6 + 3 * d
    eye = np.eye(6)
    ac, bc = np.zeros((n, nc, nc)), np.zeros((n, nc, 3))
    cc, dc = np.zeros((n, 3, nc)), np.zeros((n, 3, 3))
    for i in range(n):
        h = np.zeros((6, nc))
        h[:, :6] = eye - m_g[i] @ c  # xhat_{k|k} = h s + M y
        p_s, p_y = h.copy(), m_g[i].copy()
        for j in range(d):  # one step of the prediction: p <- A p + B v_{k-d+j}
            ph = (i + j) % n
            p_s, p_y = a[ph] @ p_s, a[ph] @ p_y
            p_s[:, 6 + 3 * j:9 + 3 * j] += b[ph]
        gain = k_g[(i + d) % n]
        cc[i], dc[i] = -gain @ p_s, -gain @ p_y
        if d == 0:
            ac[i] = a[i] @ h + b[i] @ cc[i]
            bc[i] = a[i] @ m_g[i] + b[i] @ dc[i]
        else:
            ac[i, :6] = a[i] @ h
            ac[i, :6, 6:9] += b[i]
            bc[i, :6] = a[i] @ m_g[i]
            for j in range(d - 1):
                ac[i, 6 + 3 * j:9 + 3 * j, 9 + 3 * j:12 + 3 * j] = np.eye(3)
            ac[i, 6 + 3 * (d - 1):] = cc[i]
            bc[i, 6 + 3 * (d - 1):] = dc[i]
    return ac, bc, cc, dc


def closed_loop_state_space(plant, ac, bc, cc, dc, delay_samples: int):
    """Per-sample maps z_{k+1} = F_k z_k + G_k [w_k; n_k] of the plant with a state-space controller.

    z = [x; s]; the force applied during sample k is the controller's output of sample k - d
    (for d >= 1 the first buffered command, s[6:9]; for d = 0 the output C_c s + D_c y).

    Returns
    -------
    (ndarray, ndarray)
        F (N, 6 + n_c, 6 + n_c) and the noise covariance G diag(W_d, V_d) G' of the same shape.
    """
    n, nc = ac.shape[0], ac.shape[1]
    a, b, c = plant.A_d[:n], plant.B_d[:n], plant.C_d
    ea = cc if delay_samples == 0 else np.broadcast_to(np.eye(3, nc, 6), (n, 3, nc))
    da = dc if delay_samples == 0 else np.zeros((n, 3, 3))
    f = np.zeros((n, 6 + nc, 6 + nc))
    f[:, :6, :6] = a + b @ da @ c
    f[:, :6, 6:] = b @ ea
    f[:, 6:, :6] = bc @ c
    f[:, 6:, 6:] = ac
    g = np.zeros((n, 6 + nc, 9))
    g[:, :6, :6] = np.eye(6)
    g[:, :6, 6:] = b @ da
    g[:, 6:, 6:] = bc
    noise = np.zeros((n, 9, 9))
    noise[:, :6, :6] = plant.W_d[:n]
    noise[:, 6:, 6:] = plant.V_d
    return f, g @ noise @ np.swapaxes(g, 1, 2)


def periodic_covariance(f, s, scale):
    """Stationary N-periodic solution of Sigma_{k+1} = F_k Sigma_k F_k' + S_k (scaled by ``scale``).

    Returns
    -------
    (ndarray, ndarray, float)
        Sigma (N, n, n), the monodromy eigenvalues (decreasing modulus) and the wrap residual.

    Raises
    ------
    SolverError
        A multiplier on or outside the unit circle (an unstable closed loop).
    """
    n, dim = f.shape[0], f.shape[1]
    f_s = f / scale[None, :, None] * scale[None, None, :]
    s_s = s / np.outer(scale, scale)[None]
    phi, acc = np.eye(dim), np.zeros((dim, dim))
    for k in range(n):
        phi = f_s[k] @ phi
        acc = symmetrize(f_s[k] @ acc @ f_s[k].T + s_s[k])
    mult = np.linalg.eigvals(phi)
    mult = mult[np.argsort(-np.abs(mult))]
    if np.max(np.abs(mult)) >= 1.0:
        raise SolverError(f"the delayed closed loop is unstable (largest multiplier modulus "
                          f"{np.max(np.abs(mult)):.6g})")
    cur = symmetrize(linalg.solve_discrete_lyapunov(phi, acc))
    out = np.empty((n, dim, dim))
    start = cur
    for k in range(n):
        out[k] = cur
        cur = symmetrize(f_s[k] @ cur @ f_s[k].T + s_s[k])
    wrap = float(np.linalg.norm(cur - start) / np.linalg.norm(start))
    return out * np.outer(scale, scale)[None], mult, wrap


def delay_design(design: SampledLqgDesign, *, delay_samples: int) -> DelayedLqgDesign:
    """The LQG of ``design``'s plant and weights for a loop latency of ``delay_samples`` samples.

    Parameters
    ----------
    design : SampledLqgDesign
        A periodic or LTI-derived design with ``delay_samples = 0`` (its K_k, M_k are the
        undelayed LQR and Kalman gains; module docstring).
    delay_samples : int
        Latency d >= 0 [samples], at most the N samples of a half-turn.

    Returns
    -------
    DelayedLqgDesign

    Raises
    ------
    ConfigError
        ``delay_samples`` not an integer in [0, N], or a design that is not periodic or not in the
        filter form.
    SolverError
        The delayed closed loop is unstable (a latency the design cannot cope with).
    """
    if not design.periodic or design.delay_samples != 0:
        raise ConfigError(f"design: expected a periodic or LTI sampled design with delay_samples = 0, "
                          f"got kind {design.kind!r} with delay_samples = {design.delay_samples}")
    n = design.n_gains
    d = count("delay_samples", delay_samples, minimum=0)
    if d > max_delay_samples(n):
        raise ConfigError(f"delay_samples: got {d}, expected at most {max_delay_samples(n)} (the "
                          f"samples of a half-turn pi/Omega at this rate)")
    ac, bc, cc, dc = _controller_matrices(design, d)
    f, s = closed_loop_state_space(design.plant, ac, bc, cc, dc, d)
    units = design.plant.scales()
    scale = np.concatenate([units.state, units.state, np.full(3 * d, units.force_N)])
    cov, mult, wrap = periodic_covariance(f, s, scale)
    return DelayedLqgDesign(base=design, delay_samples=d, A_c=ac, B_c=bc, C_c=cc, D_c=dc,
                            covariance=cov, closed_loop_multipliers=mult,
                            info={"wrap_residual": wrap, "period_samples": n,
                                  "latency_s": d / design.plant.sample_rate_hz})


class StateSpaceController:
    """A periodic state-space controller (:class:`DelayedLqgDesign`) in the simulator's loop.

    Sample k (t_k = k / fs) uses phase ``k mod N``: v_k = C_c s_k + D_c (y_k - r_eq),
    s_{k+1} = A_c s_k + B_c (y_k - r_eq). Run with
    ``simulate(..., controller=ctrl, sample_rate_hz=fs, delay_samples=design.delay_samples)``.

    Parameters
    ----------
    design : DelayedLqgDesign
    n_particles : int
    initial_state : ndarray (n_particles, n_c), optional
        s_0 [m, m/s, N] used by :meth:`reset` (default zero).
    """

    def __init__(self, design: DelayedLqgDesign, n_particles: int, *, initial_state=None):
        self.design = design
        self.n_particles = count("n_particles", n_particles, minimum=1)
        self.fs = design.plant.sample_rate_hz
        self.equilibrium = design.plant.equilibrium_m
        nc = design.n_controller_state
        self._initial = (np.zeros((self.n_particles, nc)) if initial_state is None
                         else np.array(initial_state, float).reshape(self.n_particles, nc))
        self.reset()

    def reset(self) -> None:
        """Restart at sample 0 from the initial state."""
        self.state = self._initial.copy()
        self._last_k = -1

    def sample_index(self, t: float) -> int:
        """Sample number k = t fs of a call at ``t`` [s], checked to follow the previous one."""
        kf = t * self.fs
        k = round(kf)
        if abs(kf - k) > 1e-6 or k != self._last_k + 1:
            raise ConfigError(f"controller called at t = {t:.9g} s (sample {kf:.6f}) after sample "
                              f"{self._last_k}: the simulator's sample period must be 1/fs = "
                              f"{1 / self.fs:.9g} s")
        self._last_k = k
        return k

    def step(self, t: float, y: np.ndarray) -> np.ndarray:
        """Force command [N] (n_particles, 3) from the lab positions y [m] at time t [s]."""
        i = self.sample_index(t) % self.design.n_gains
        des = self.design
        y_rel = np.nan_to_num(np.asarray(y, float) - self.equilibrium)
        v = self.state @ des.C_c[i].T + y_rel @ des.D_c[i].T
        self.state = self.state @ des.A_c[i].T + y_rel @ des.B_c[i].T
        return v

