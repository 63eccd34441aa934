"""The sampled lab-frame LQG as the simulator runs it.

:class:`PeriodicLqgController` executes a :class:`~saddlectl.control.sampled.SampledLqgDesign`
(periodic, LTI-derived or finite-horizon) in the controller form of its ``delay_samples`` (see
:mod:`saddlectl.control.sampled`), with the :class:`~saddlectl.control.kalman.KalmanFilter` in gain
form as the estimator. Runs of designs on the simulator are checks on the plant:
:func:`saddlectl.verification.designs.simulate_designs`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from saddlectl.control.kalman import KalmanFilter
from saddlectl.errors import ConfigError, SolverError

if TYPE_CHECKING:
    from saddlectl.control.sampled import SampledLqgDesign

__all__ = ["PeriodicLqgController"]


# ------------------------------------------------------------------------------------------------
# controller
# ------------------------------------------------------------------------------------------------


class PeriodicLqgController:
    """Sampled lab-frame LQG for :func:`saddlectl.simulator.simulate` (controller protocol).

    Sample k (t_k = k / fs, k = round(t fs)) uses the gains of index ``k mod N`` (periodic and
    LTI designs) or ``k`` (finite-horizon designs). The state is the lab state relative to the
    equilibrium (0, 0, z_eq); the estimator is the :class:`~saddlectl.control.kalman.KalmanFilter`
    in gain form (filter form for ``delay_samples=0``, predictor form for 1). Run it with
    ``simulate(..., controller=ctrl, sample_rate_hz=fs, delay_samples=design.delay_samples)`` and
    an integrator step with 1 / (fs dt_s) an integer.

    Parameters
    ----------
    design : SampledLqgDesign
    n_particles : int
    initial_estimate : ndarray (n_particles, 6), optional
        A priori estimate xhat_{0|-1} [m, m/s] used by :meth:`reset` (default zero), e.g. from
        :meth:`SampledLqgDesign.stationary_initial_states`.

    Attributes
    ----------
    estimator : KalmanFilter
        The per-particle estimates.
    u_applied : ndarray (n_particles, 3)
        The command applied during the current sample [N].

    Notes
    -----
    The controller does not see the simulator's force clipping (``force_limit_N``); escaped
    particles (NaN rows) are fed zeros.
    """

    def __init__(self, design: SampledLqgDesign, n_particles: int, *, initial_estimate=None):
        self.design = design
        self.n_particles = int(n_particles)
        self.fs = design.plant.sample_rate_hz
        self.equilibrium = design.plant.equilibrium_m
        self.estimator = KalmanFilter(design.plant.C_d, self.n_particles,
                                      initial_estimate=initial_estimate)
        self.reset()

    @property
    def x_hat(self) -> np.ndarray:
        """Current estimates (n_particles, 6) [m, m/s] (a priori for the next sample)."""
        return self.estimator.x_hat

    def reset(self) -> None:
        """Restart at sample 0 with the initial estimate and no pending command."""
        self.estimator.reset()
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
        des, plant, est = self.design, self.design.plant, self.estimator
        y_rel = np.nan_to_num(np.asarray(y, float) - self.equilibrium)
        if des.delay_samples == 0:
            x_f = est.update(y_rel, gain=des.M[i])
            u = -x_f @ des.K[i].T
            est.predict(plant.A_d[i], input_matrix=plant.B_d[i], u=u)
            self.u_applied = u
            return u
        # predictor form: u_applied is the command applied during this sample
        x_next = est.predict_with_innovation(plant.A_d[i], y_rel, gain=des.L[i],
                                             input_matrix=plant.B_d[i], u=self.u_applied)
        u_next = -x_next @ des.K[self._index(k + 1) if des.periodic
                                 else min(k + 1, des.n_gains - 1)].T
        self.u_applied = u_next
        return u_next
