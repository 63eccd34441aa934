"""Controller design and closed-loop analysis: periodic Riccati equations, LTI and sampled periodic LQG,
the Kalman filter, closed-loop covariances, MPC, and exportable gain designs with their checks.

``from saddlectl.control import periodic_care`` works; the modules are imported on first use (some
pull in cvxpy or numba). The names below are what a user calls; everything else stays importable
from its module (:mod:`saddlectl.control.riccati`, :mod:`~saddlectl.control.lqg`,
:mod:`~saddlectl.control.sampled`, :mod:`~saddlectl.control.sampled_controller`,
:mod:`~saddlectl.control.kalman`, :mod:`~saddlectl.control.closed_loop`,
:mod:`saddlectl.control.mpc`, :mod:`~saddlectl.control.design`,
:mod:`~saddlectl.control.design_check`, :mod:`~saddlectl.control.exact_sampling`).
"""

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from saddlectl.control.closed_loop import closed_loop_covariance, closed_loop_energy
    from saddlectl.control.design import GainDesign, as_gain_design
    from saddlectl.control.design_check import CheckStatus, DesignCheck, check_design
    from saddlectl.control.kalman import KalmanFilter, stationary_kalman
    from saddlectl.control.lqg import (
        LqgDesign,
        RotatingLqgController,
        ScheduledLqgController,
        design_lti_lqg,
    )
    from saddlectl.control.mpc import MpcController, MpcSettings
    from saddlectl.control.riccati import (
        PeriodicCareSolution,
        PeriodicDareSolution,
        periodic_care,
        periodic_dare,
    )
    from saddlectl.control.sampled import (
        SampledLqgDesign,
        best_lti_lqg,
        design_finite_horizon_lqg,
        design_periodic_lqg,
        design_sampled_lti_lqg,
    )
    from saddlectl.control.sampled_controller import PeriodicLqgController

__all__ = [
    "CheckStatus",
    "DesignCheck",
    "GainDesign",
    "KalmanFilter",
    "LqgDesign",
    "MpcController",
    "MpcSettings",
    "PeriodicCareSolution",
    "PeriodicDareSolution",
    "PeriodicLqgController",
    "RotatingLqgController",
    "SampledLqgDesign",
    "ScheduledLqgController",
    "as_gain_design",
    "best_lti_lqg",
    "check_design",
    "closed_loop_covariance",
    "closed_loop_energy",
    "design_finite_horizon_lqg",
    "design_lti_lqg",
    "design_periodic_lqg",
    "design_sampled_lti_lqg",
    "periodic_care",
    "periodic_dare",
    "stationary_kalman",
]

if not TYPE_CHECKING:
    from saddlectl.lazy import lazy_exports

    __getattr__, __dir__ = lazy_exports(__name__, globals())
