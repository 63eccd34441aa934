"""The discrete Kalman filter of every controller in :mod:`saddlectl.control` (one implementation).

Model
-----
    x_{k+1} = A_k x_k + B_k u_k + w_k,   Cov(w_k) = W_k,
    y_k     = C x_k + v_k,               Cov(v_k) = V,

for the controllers the lab state relative to the equilibrium [m, m/s], the lab force [N] and the
measured lab positions [m] (:class:`~saddlectl.linear.sampled.SampledLabPlant`); the
functions themselves work in any consistent units.

Covariance form
---------------
With the a priori covariance P = P_{k|k-1}:

    S = C P C' + V,   M_k = P C' S^-1                  (measurement-update gain),
    xhat_{k|k} = xhat_{k|k-1} + M_k (y_k - C xhat_{k|k-1}),
    P_{k|k} = (I - M C) P (I - M C)' + M V M'         (Joseph form; or P - M C P),
    xhat_{k+1|k} = A_k xhat_{k|k} + B_k u_k,   P_{k+1|k} = A_k P_{k|k} A_k' + W_k.

:func:`measurement_update` and :func:`time_update` are these steps (batched over leading axes),
:func:`kalman_recursion` runs them along a time-varying plant (batched over initial covariances)
and :func:`stationary_kalman` gives the stationary gain of a time-invariant plant
(:func:`scipy.linalg.solve_discrete_are` on the dual problem, in scaled units).

Gain form
---------
The covariance does not depend on the measurements, so gains can be computed beforehand: the
filter form uses M_k as above, the predictor form (one sample of computation delay) the predictor
gain L_k = A_k M_k,

    xhat_{k+1|k} = A_k xhat_{k|k-1} + B_k u_k + L_k (y_k - C xhat_{k|k-1}).

:class:`KalmanFilter` holds one estimate per particle of an ensemble and runs either form: with an
``initial_covariance`` it tracks the (shared) covariance and computes M_k itself, otherwise each
step is given its gain. It is the estimator of
:class:`~saddlectl.control.sampled_controller.PeriodicLqgController` (gain form, periodic / finite-horizon /
LTI gains), :class:`~saddlectl.control.mpc.MpcController` (covariance form) and
:class:`~saddlectl.control.lqg.RotatingLqgController` (gain form: the exact sampled Kalman–Bucy
filter written in predictor form).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg

from saddlectl.errors import ConfigError
from saddlectl.linalg.symmetric import symmetrize

__all__ = [
    "KalmanFilter",
    "KalmanRecursion",
    "MeasurementUpdate",
    "StationaryKalman",
    "kalman_recursion",
    "measurement_update",
    "stationary_kalman",
    "time_update",
]


@dataclass(frozen=True)
class MeasurementUpdate:
    """Result of :func:`measurement_update`.

    Attributes
    ----------
    gain : ndarray (..., n, p)
        M = P C' (C P C' + V)^-1 [state unit per measurement unit].
    covariance : ndarray (..., n, n)
        A posteriori covariance P_{k|k} [squared state units].
    """

    gain: np.ndarray
    covariance: np.ndarray


def measurement_update(covariance, measurement_matrix, measurement_covariance, *,
                       joseph: bool = True) -> MeasurementUpdate:
    """Gain and a posteriori covariance of one measurement y = C x + v (batched over leading axes).

    Parameters
    ----------
    covariance : array_like (..., n, n)
        A priori covariance P_{k|k-1} [squared state units, e.g. m^2, m^2/s, m^2/s^2].
    measurement_matrix : array_like (p, n)
        C [measurement unit per state unit].
    measurement_covariance : array_like (p, p)
        V = Cov(v) [squared measurement units, e.g. m^2].
    joseph : bool
        Joseph form (I - M C) P (I - M C)' + M V M' (default) or P - M C P.

    Returns
    -------
    MeasurementUpdate
    """
    p = np.asarray(covariance, float)
    c = np.asarray(measurement_matrix, float)
    v = np.asarray(measurement_covariance, float)
    gain, post = _update(p, c, v, joseph)
    return MeasurementUpdate(gain=gain, covariance=symmetrize(post))


def _update(p, c, v, joseph):
    """Gain and (not yet symmetrised) a posteriori covariance; arrays already converted."""
    cp = c @ p
    gain = np.swapaxes(np.linalg.solve(cp @ c.T + v, cp), -1, -2)
    if joseph:
        i_mc = np.eye(p.shape[-1]) - gain @ c
        return gain, i_mc @ p @ np.swapaxes(i_mc, -1, -2) + gain @ v @ np.swapaxes(gain, -1, -2)
    return gain, p - gain @ cp


def time_update(covariance, transition, noise_covariance) -> np.ndarray:
    """A priori covariance A P A' + W of the next sample (batched over leading axes).

    Parameters
    ----------
    covariance : array_like (..., n, n)
        A posteriori covariance P_{k|k} [squared state units].
    transition : array_like (..., n, n)
        A_k [1, s, 1/s for the lab state].
    noise_covariance : array_like (..., n, n)
        W_k [squared state units].

    Returns
    -------
    ndarray (..., n, n)
        P_{k+1|k}.
    """
    a = np.asarray(transition, float)
    return symmetrize(a @ np.asarray(covariance, float) @ np.swapaxes(a, -1, -2)
                + np.asarray(noise_covariance, float))


@dataclass(frozen=True)
class KalmanRecursion:
    """Result of :func:`kalman_recursion` (leading axes: those of the initial covariances).

    Attributes
    ----------
    gains : ndarray (..., n_steps, n, p)
        Measurement-update gains M_k.
    prior_covariances : ndarray (..., n_steps, n, n)
        P_{k|k-1}, k = 0 .. n_steps - 1 (the first is the initial covariance).
    final_covariance : ndarray (..., n, n)
        P_{n_steps|n_steps-1}.
    """

    gains: np.ndarray
    prior_covariances: np.ndarray
    final_covariance: np.ndarray


def kalman_recursion(transitions, measurement_matrix, noise_covariances, measurement_covariance,
                     initial_covariance, *, joseph: bool = True) -> KalmanRecursion:
    """Covariance recursion of the filter along a time-varying plant.

    Parameters
    ----------
    transitions : array_like (n_steps, n, n)
        A_k [1, s, 1/s for the lab state].
    measurement_matrix : array_like (p, n)
        C.
    noise_covariances : array_like (n_steps, n, n)
        W_k [squared state units].
    measurement_covariance : array_like (p, p)
        V [squared measurement units].
    initial_covariance : array_like (..., n, n)
        P_{0|-1}; leading axes run independent recursions (e.g. two bracketing starts).
    joseph : bool
        Form of the measurement update (:func:`measurement_update`).

    Returns
    -------
    KalmanRecursion
    """
    a = np.asarray(transitions, float)
    w = np.asarray(noise_covariances, float)
    c = np.asarray(measurement_matrix, float)
    v = np.asarray(measurement_covariance, float)
    p = np.asarray(initial_covariance, float)
    n_steps, n = a.shape[0], a.shape[-1]
    if a.shape != (n_steps, n, n) or w.shape != a.shape or p.shape[-2:] != (n, n):
        raise ConfigError(f"kalman_recursion: expected transitions and noise (n_steps, {n}, {n}) and "
                          f"initial covariances (..., {n}, {n}), got {a.shape}, {w.shape}, {p.shape}")
    lead = p.shape[:-2]
    gains = np.empty((n_steps, *lead, n, c.shape[0]))
    priors = np.empty((n_steps, *lead, n, n))
    for k in range(n_steps):  # the hot loop of long finite-horizon designs: no extra copies
        gain, post = _update(p, c, v, joseph)
        gains[k], priors[k] = gain, p
        p = a[k] @ post @ a[k].T + w[k]
        p = 0.5 * (p + np.swapaxes(p, -1, -2))
    return KalmanRecursion(gains=np.moveaxis(gains, 0, -3), prior_covariances=np.moveaxis(priors, 0, -3),
                           final_covariance=p)


@dataclass(frozen=True)
class StationaryKalman:
    """Result of :func:`stationary_kalman`.

    Attributes
    ----------
    gain : ndarray (n, p)
        Measurement-update gain M = P C' (C P C' + V)^-1.
    predictor_gain : ndarray (n, p)
        L = A M.
    covariance : ndarray (n, n)
        Stationary a priori covariance P (the stabilising solution of the filter DARE).
    """

    gain: np.ndarray
    predictor_gain: np.ndarray
    covariance: np.ndarray


def stationary_kalman(transition, measurement_matrix, noise_covariance, measurement_covariance, *,
                      state_scale=None, output_scale: float = 1.0) -> StationaryKalman:
    """Stationary filter of a time-invariant plant (filter DARE by duality, in scaled units).

    P = A P A' - A P C' (C P C' + V)^-1 C P A' + W is solved by
    :func:`scipy.linalg.solve_discrete_are` (A', C', W, V) in the units x = diag(d) x~,
    y = ``output_scale`` y~, with W~ and V~ divided by ||W~|| (which leaves the gain unchanged), so
    that SI data spanning many decades stay O(1).

    Parameters
    ----------
    transition : array_like (n, n)
        A.
    measurement_matrix : array_like (p, n)
        C.
    noise_covariance : array_like (n, n)
        W [squared state units].
    measurement_covariance : array_like (p, p)
        V [squared measurement units].
    state_scale : array_like (n,), optional
        d [state units] (default ones).
    output_scale : float
        Measurement unit [measurement units].

    Returns
    -------
    StationaryKalman
    """
    a = np.asarray(transition, float)
    c = np.asarray(measurement_matrix, float)
    w = np.asarray(noise_covariance, float)
    v = np.asarray(measurement_covariance, float)
    d = np.ones(a.shape[0]) if state_scale is None else np.asarray(state_scale, float)
    di = 1.0 / d
    w_s = w * np.outer(di, di)
    cost = float(np.linalg.norm(w_s, 2)) or 1.0
    p_s = linalg.solve_discrete_are(a.T * d[:, None] * di[None, :], c.T * d[:, None] / output_scale,
                                    w_s / cost, v / output_scale**2 / cost)
    p = symmetrize(cost * p_s * np.outer(d, d))
    gain = measurement_update(p, c, v).gain
    return StationaryKalman(gain=gain, predictor_gain=a @ gain, covariance=p)


class KalmanFilter:
    """Kalman filter of an ensemble: one estimate per particle, one shared covariance (module docstring).

    Parameters
    ----------
    measurement_matrix : array_like (p, n)
        C.
    n_particles : int
        Ensemble size.
    initial_estimate : array_like (n_particles, n), optional
        xhat_{0|-1} [state units] (default zero).
    initial_covariance : array_like (n, n), optional
        P_{0|-1} [squared state units]: covariance form (gains from the covariance). None: gain form
        (every update is given its gain).
    measurement_covariance : array_like (p, p), optional
        V [squared measurement units] (covariance form).
    joseph : bool
        Form of the covariance measurement update.

    Attributes
    ----------
    x_hat : ndarray (n_particles, n)
        Current estimates (after :meth:`update`: xhat_{k|k}; after :meth:`predict`: xhat_{k+1|k}).
    covariance : ndarray (n, n) or None
        Current covariance (covariance form).
    """

    def __init__(self, measurement_matrix, n_particles: int, *, initial_estimate=None,
                 initial_covariance=None, measurement_covariance=None, joseph: bool = True):
        self.C = np.asarray(measurement_matrix, float)
        self.n_particles = int(n_particles)
        n = self.C.shape[1]
        self.initial_estimate = (None if initial_estimate is None
                                 else np.array(initial_estimate, float, copy=True))
        if self.initial_estimate is not None and self.initial_estimate.shape != (self.n_particles, n):
            raise ConfigError(f"initial_estimate: expected shape ({self.n_particles}, {n}), got "
                              f"{self.initial_estimate.shape}")
        self.initial_covariance = (None if initial_covariance is None
                                   else symmetrize(np.asarray(initial_covariance, float)))
        self.V = None if measurement_covariance is None else np.asarray(measurement_covariance, float)
        if self.initial_covariance is not None and self.V is None:
            raise ConfigError("measurement_covariance: the covariance form needs V")
        self.joseph = bool(joseph)
        self.reset()

    @property
    def n_states(self) -> int:
        """n."""
        return int(self.C.shape[1])

    def reset(self) -> None:
        """Back to the initial estimates (and covariance)."""
        self.x_hat = (np.zeros((self.n_particles, self.n_states)) if self.initial_estimate is None
                      else self.initial_estimate.copy())
        self.covariance = None if self.initial_covariance is None else self.initial_covariance.copy()

    def innovation(self, y, *, valid=None) -> np.ndarray:
        """y - C xhat (n_particles, p); rows with ``valid`` False are zero."""
        innov = np.asarray(y, float) - self.x_hat @ self.C.T
        if valid is not None:
            innov = np.where(np.asarray(valid, bool)[:, None], innov, 0.0)
        return innov

    def update(self, y, *, gain=None, valid=None) -> np.ndarray:
        """Measurement update with y (n_particles, p); returns xhat_{k|k}.

        ``gain`` M_k (n, p) in gain form; in covariance form it is computed (and the covariance
        updated). ``valid`` (n_particles,) marks the rows whose measurement is used.
        """
        if gain is None:
            if self.covariance is None:
                raise ConfigError("gain: the filter is in gain form (no initial_covariance); give "
                                  "the gain")
            upd = measurement_update(self.covariance, self.C, self.V, joseph=self.joseph)
            gain, self.covariance = upd.gain, upd.covariance
        self.x_hat = self.x_hat + self.innovation(y, valid=valid) @ np.asarray(gain).T
        return self.x_hat

    def predict(self, transition, *, input_matrix=None, u=None, noise_covariance=None) -> np.ndarray:
        """Time update xhat <- A xhat + B u (and P <- A P A' + W in covariance form)."""
        a = np.asarray(transition, float)
        x = self.x_hat @ a.T
        if u is not None:
            x = x + np.asarray(u, float) @ np.asarray(input_matrix, float).T
        if self.covariance is not None:
            if noise_covariance is None:
                raise ConfigError("noise_covariance: the covariance form needs W_k")
            self.covariance = time_update(self.covariance, a, noise_covariance)
        self.x_hat = x
        return self.x_hat

    def predict_with_innovation(self, transition, y, *, gain, input_matrix=None, u=None,
                                valid=None) -> np.ndarray:
        """Predictor form xhat_{k+1|k} = A xhat + B u + L (y - C xhat) with the predictor gain
        ``gain`` L_k (n, p) (gain form); returns xhat_{k+1|k}."""
        if self.covariance is not None:
            raise ConfigError("predict_with_innovation: the filter tracks a covariance; use update "
                              "and predict")
        innov = self.innovation(y, valid=valid)
        x = self.x_hat @ np.asarray(transition, float).T
        if u is not None:
            x = x + np.asarray(u, float) @ np.asarray(input_matrix, float).T
        self.x_hat = x + innov @ np.asarray(gain, float).T
        return self.x_hat
