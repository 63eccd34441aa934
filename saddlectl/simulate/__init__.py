"""Nonlinear stochastic plant simulator.

``saddlectl.simulate(model, omega=..., ...)`` runs :func:`saddlectl.simulate.core.simulate`: the
package itself is callable, so the documented interface ``saddlectl.simulate(...)`` and the
sub-modules (``saddlectl.simulate.kernels``, ``.analysis``, ...) live under one name.
"""

import sys
import types

from saddlectl.simulate.core import radial_distance, simulate, to_rotating_frame
from saddlectl.simulate.feedback import ColdDamping, Controller
from saddlectl.simulate.schedule import OmegaSchedule

__all__ = ["ColdDamping", "Controller", "OmegaSchedule", "radial_distance", "simulate",
           "to_rotating_frame"]


class _CallablePackage(types.ModuleType):
    """Module type whose call forwards to :func:`simulate`."""

    def __call__(self, *args, **kwargs):
        return simulate(*args, **kwargs)


sys.modules[__name__].__class__ = _CallablePackage
