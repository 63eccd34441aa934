"""Periodic Riccati equations: continuous-time (periodic CARE) and discrete-time (periodic DARE).

The rotating saddle trap makes the particle dynamics, seen by lab-frame detectors, periodic in
time with the rotation period ``T``. Optimal state feedback (LQR) and optimal estimation
(Kalman–Bucy / Kalman) then need the *periodic stabilising solution* of a Riccati equation:

* :func:`periodic_care` (:mod:`saddlectl.control.riccati.care`): ``-dX/dt = A'X + XA - X B R^-1
  B' X + Q``, ``X(t + T) = X(t)`` (control form) or the Kalman–Bucy covariance equation (filter
  form), by multiple shooting on the Hamiltonian system
  (:mod:`saddlectl.control.riccati.hamiltonian`, Magnus-6 steps of :mod:`saddlectl.linalg.magnus`)
  and collapsed pencil products (:mod:`saddlectl.linalg.pencils`). Result:
  :class:`PeriodicCareSolution`.
* :func:`periodic_dare` (:mod:`saddlectl.control.riccati.dare`): ``X_k = Q_k + A_k' X_{k+1} A_k -
  ...``, ``X_N = X_0`` (control) or the one-step predictor covariance (filter), from the
  periodic extended symplectic pencils. Result: :class:`PeriodicDareSolution`.

Both results are read the same way: ``X(t)`` / ``X(k)`` (a callable of the time in s, or of the
step index), ``K(...)`` (``L(...)`` for the filter) and the node arrays ``X_grid``, ``K_grid``.
The stable deflating subspace of a collapsed pencil becomes ``X`` in
:mod:`saddlectl.control.riccati.common`.

Units: ``t`` and ``period_s`` in s; ``A`` in 1/s; ``X`` in units of the cost per squared state
unit (filter: squared state units); ``K`` in input units per state unit.
"""

from saddlectl.control.riccati.care import PeriodicCareSolution, periodic_care
from saddlectl.control.riccati.dare import PeriodicDareSolution, periodic_dare

__all__ = [
    "PeriodicCareSolution",
    "PeriodicDareSolution",
    "periodic_care",
    "periodic_dare",
]
