"""The sampled lab-frame LQG as the simulator runs it, and runs of designs on the simulator.

:class:`PeriodicLqgController` executes a :class:`~saddlectl.control.sampled.SampledLqgDesign`
(periodic, LTI-derived or finite-horizon) in the controller form of its ``delay_samples`` (see
:mod:`saddlectl.control.sampled`), with the :class:`~saddlectl.control.kalman.KalmanFilter` in gain
form as the estimator; :func:`simulate_designs` runs designs on
:func:`saddlectl.simulator.simulate` and compares the energies with the predicted ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import numpy as np
from scipy import constants as sc

from saddlectl.control.kalman import KalmanFilter
from saddlectl.control.lqg import energy_weights
from saddlectl.errors import ConfigError, SolverError
from saddlectl.frames import inverse_frame_transform
from saddlectl.quantum.normal_modes import normal_modes

if TYPE_CHECKING:
    from saddlectl.control.sampled import SampledLqgDesign

__all__ = ["DesignSimulation", "PeriodicLqgController", "simulate_designs"]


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


# ------------------------------------------------------------------------------------------------
# running designs on the simulator
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DesignSimulation:
    """One design of :func:`simulate_designs` (``result["key"]`` works too, for one release).

    Attributes
    ----------
    simulated_energy_J, simulated_energy_sigma_J : ndarray (3,)
        Simulated rotating-frame energy per axis [J] and its sigma (std over particles of the
        per-particle time average / sqrt(n)).
    predicted_energy_J : ndarray (3,)
        Predicted energy at the same samples [J].
    simulated_mode_occupations, predicted_mode_occupations : ndarray (3,)
        Occupations of the normal modes of the rotating-frame Hamiltonian (slow transverse, fast
        transverse, axial; :mod:`saddlectl.quantum.normal_modes`), from the pooled simulated
        covariance and from the predicted covariance averaged over the samples of a half-turn;
        NaN for a focus that changes shape as it turns (no constant normal modes).
    simulated_kinetic_temperature_K_lab, predicted_kinetic_temperature_K_lab : ndarray (3,)
        Lab-frame kinetic temperatures ``m <v_i^2> / k_B`` (x, y, z) [K] at the sample instants.
    survived : float
        Fraction of the particles that stayed trapped.
    per_particle_energy_J : ndarray (n_alive, 3)
        Time-averaged energy per surviving particle [J].
    """

    simulated_energy_J: np.ndarray
    simulated_energy_sigma_J: np.ndarray
    predicted_energy_J: np.ndarray
    simulated_mode_occupations: np.ndarray
    predicted_mode_occupations: np.ndarray
    simulated_kinetic_temperature_K_lab: np.ndarray
    predicted_kinetic_temperature_K_lab: np.ndarray
    survived: float
    per_particle_energy_J: np.ndarray

    def __getitem__(self, key: str):
        if key not in {f.name for f in fields(self)}:
            raise KeyError(key)
        return getattr(self, key)


def simulate_designs(model, designs: dict[str, SampledLqgDesign], *, n_particles: int,
                     duration_s: float, dt_s: float, seed: int, plant: str = "full",
                     warmup_s: float = 0.0) -> dict[str, DesignSimulation]:
    """Run periodic / LTI designs on :func:`saddlectl.simulator.simulate` and compare with the prediction.

    Each design starts from its own predicted stationary distribution at sample 0
    (:meth:`SampledLqgDesign.stationary_initial_states`, drawn with ``seed``) and is simulated with
    the same simulator ``seed`` (common random numbers), the integrator step ``dt_s`` (1/(fs dt_s)
    must be an integer) and the chosen ``plant``; samples before ``warmup_s`` are discarded.

    Parameters
    ----------
    model : TrapModel
    designs : dict of str to SampledLqgDesign
        Constant-Omega (periodic or LTI) designs by name.
    n_particles : int
    duration_s, dt_s : float
        Simulated time and integrator step [s].
    seed : int
    plant : str
        Simulator plant (``"full"`` or ``"linear"``).
    warmup_s : float
        Discarded initial time [s].

    Returns
    -------
    dict of str to DesignSimulation
    """
    from saddlectl.simulator.core import simulate

    out: dict[str, DesignSimulation] = {}
    for name, des in designs.items():
        fs = des.plant.sample_rate_hz
        chunk = round(1.0 / (fs * dt_s))
        if abs(chunk * fs * dt_s - 1.0) > 1e-9:
            raise ConfigError(f"dt_s: 1/(fs dt_s) = {1 / (fs * dt_s):.9g} must be an integer")
        states, estimates = des.stationary_initial_states(np.random.default_rng(seed), n_particles)
        ctrl = (des.make_controller(n_particles, initial_estimate=estimates)  # delayed, fixed point
                if hasattr(des, "make_controller")
                else PeriodicLqgController(des, n_particles, initial_estimate=estimates))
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
        per = pred_all.energy_per_sample_J
        idx = ks[keep] % des.n_gains if des.periodic else ks[keep]
        pred = per[idx].mean(axis=0)
        sim = e.mean(axis=0)
        sig = e.std(axis=0, ddof=1) / math.sqrt(e.shape[0])
        pooled = rot.reshape(-1, 6)
        pooled = pooled[np.all(np.isfinite(pooled), axis=1)]
        lab_cov = des.state_covariance  # one half-turn of samples: the turn average
        t_inv_pred = inverse_frame_transform(des.plant.theta0_rad + des.plant.omega_rad_s
                                             * np.arange(lab_cov.shape[0]) / fs, des.plant.omega_rad_s)
        rot_pred = (t_inv_pred @ lab_cov @ np.swapaxes(t_inv_pred, 1, 2)).mean(axis=0)
        lab_v = x[keep][:, alive][..., 3:]
        if model.rigid:
            modes = normal_modes(model, des.plant.omega_rad_s)
            occupations = (modes.occupations(pooled.T @ pooled / max(len(pooled), 1)),
                           modes.occupations(rot_pred))
        else:  # a focus that changes shape as it turns has no constant normal modes
            occupations = (np.full(3, np.nan), np.full(3, np.nan))
        out[name] = DesignSimulation(
            simulated_energy_J=sim, simulated_energy_sigma_J=sig, predicted_energy_J=pred,
            simulated_mode_occupations=occupations[0], predicted_mode_occupations=occupations[1],
            simulated_kinetic_temperature_K_lab=model.mass_kg * np.mean(lab_v**2, axis=(0, 1)) / sc.k,
            predicted_kinetic_temperature_K_lab=model.mass_kg * np.diagonal(
                lab_cov, axis1=1, axis2=2)[:, 3:].mean(axis=0) / sc.k,
            survived=float(alive.mean()), per_particle_energy_J=e)
    return out
