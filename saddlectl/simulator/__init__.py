"""Nonlinear stochastic plant simulator (the plant every design is checked on).

The documented entry point is the plain function :func:`saddlectl.simulate`, which is
:func:`saddlectl.simulator.core.simulate`. The names below are imported on first use (the simulator
needs numba).
"""

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from saddlectl.simulator.core import radial_distance, simulate, to_rotating_frame
    from saddlectl.simulator.feedback import ColdDamping, Controller
    from saddlectl.simulator.records import simulate_record
    from saddlectl.simulator.schedule import OmegaSchedule

__all__ = ["ColdDamping", "Controller", "OmegaSchedule", "radial_distance", "simulate",
           "simulate_record", "to_rotating_frame"]

if not TYPE_CHECKING:
    from saddlectl.lazy import lazy_exports

    __getattr__, __dir__ = lazy_exports(__name__, globals())
