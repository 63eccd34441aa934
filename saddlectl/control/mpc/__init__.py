"""LTV MPC of the feedback forces during a rotation protocol.

* :mod:`saddlectl.control.mpc.controller`: the controller (:class:`MpcController`, its
  :class:`MpcSettings`), the unconstrained finite-horizon gains and the closed-loop prediction
  (cvxpy + Clarabel; importing this package imports cvxpy);
* :mod:`saddlectl.control.mpc.condensed`: the horizon QPs condensed and solved for the whole
  ensemble at once (certified unconstrained optima, Clarabel for the rest), the form the C export
  ships.
"""

from saddlectl.control.mpc.controller import (
    MpcController,
    MpcSettings,
    predict_closed_loop,
    unconstrained_gains,
)

__all__ = ["MpcController", "MpcSettings", "predict_closed_loop", "unconstrained_gains"]
