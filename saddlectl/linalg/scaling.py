"""State scaling of the trap's 6-state ``[r, v]``: the one diagonal scale that keeps its matrices
well conditioned (positions in a length, velocities in that length times a rate)."""

from __future__ import annotations

import numpy as np

__all__ = ["state_scale"]


def state_scale(length_m: float, rate_rad_s: float) -> np.ndarray:
    """Scale (6,) of the state [m, m/s]: positions in units of ``length_m``, velocities in
    ``length_m * rate_rad_s``.

    Parameters
    ----------
    length_m : float
        Length unit of the positions [m].
    rate_rad_s : float
        Rate [rad/s] that turns the length unit into the velocity unit.

    Returns
    -------
    ndarray (6,)
        ``[length_m] * 3 + [length_m * rate_rad_s] * 3`` [m, m/s].
    """
    return np.array([length_m] * 3 + [length_m * rate_rad_s] * 3)
