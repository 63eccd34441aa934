"""Rotation schedules Omega(t) of the simulator: the simulator's name for :class:`saddlectl.drive.Drive`.

The simulator takes a :class:`~saddlectl.drive.Drive` (or anything :meth:`Drive.coerce` turns into
one). :class:`OmegaSchedule` is kept as a constructor of drives under its historical name.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from saddlectl.drive import Drive

__all__ = ["OmegaSchedule"]


class OmegaSchedule(Drive):
    """Historical name of :class:`~saddlectl.drive.Drive`: every constructor returns a ``Drive``.

    ``OmegaSchedule.constant``, ``.piecewise_linear``, ``.from_callable`` and ``.coerce`` are
    those of :class:`~saddlectl.drive.Drive`; ``OmegaSchedule(omega, theta, description)`` is
    ``Drive.from_callable(omega, antiderivative=theta, description=description)``. No object is
    ever an instance of this class (test ``isinstance(x, Drive)``).

    Parameters
    ----------
    omega : callable
        ``omega(t)`` -> Omega [rad/s], vectorised over times t [s].
    theta : callable
        ``theta(t)`` -> its exact integral from 0 [rad] (0 at t = 0).
    description : str
        Text for :attr:`Drive.description`.
    """

    __slots__ = ()

    def __new__(cls, omega: Callable[[np.ndarray], np.ndarray],
                theta: Callable[[np.ndarray], np.ndarray], description: str) -> Drive:
        return Drive.from_callable(omega, antiderivative=theta, description=description)
