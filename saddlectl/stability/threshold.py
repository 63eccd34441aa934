"""The exact stability threshold Omega_c of the periodic linearisation (Floquet), for any focus.

For a focus that rotates rigidly with the saddle (the paraxial model, a vectorial focus with
circular polarisation) the rotating-frame linearisation is constant and the threshold is that of
its eigenvalues (:meth:`~saddlectl.model.TrapModel.omega_c_numerical`). A vectorial focus with a
linear polarisation changes shape as it turns (a modulation at 2 Omega in the rotating frame): the
true threshold is that of the lab-frame periodic system (:mod:`saddlectl.stability.lab_frame`),
found here by a scan and a bisection of its Floquet growth rate.
"""

from __future__ import annotations

import math

import numpy as np

from saddlectl.errors import ConfigError
from saddlectl.stability.lab_frame import lab_frame_system

__all__ = ["omega_c_floquet"]


def _growth(model, omega: float) -> float:
    return float(lab_frame_system(model, omega, frame="lab").floquet().growth_rate_per_s)


def omega_c_floquet(model, *, low_ratio: float = 0.5, high_ratio: float = 3.0, n_scan: int = 41,
                    rtol: float = 1e-6) -> float:
    """Lowest Omega [rad/s] above which the periodic linearisation at z_eq is stable up to ``high_ratio``.

    Scans ``n_scan`` rates from ``low_ratio`` to ``high_ratio`` times the closed-form Omega_c of the
    (orientation-averaged) focal shape, takes the last unstable rate below the stable stretch that
    reaches ``high_ratio``, and bisects the boundary there to ``rtol``. Instability bands above it
    (parametric resonances of the shape modulation) are not part of the threshold.

    Parameters
    ----------
    model : TrapModel
    low_ratio, high_ratio : float
        Scan range in units of the closed-form Omega_c.
    n_scan : int
        Scan points.
    rtol : float
        Relative accuracy.

    Returns
    -------
    float
        The threshold [rad/s]; ``nan`` if the trap is not stable at ``high_ratio`` x Omega_c.

    Raises
    ------
    ConfigError
        The focus has no saddle (no anti-trapping direction: Omega_c = 0).
    """
    reference = model.omega_c_closed_form()
    if not reference > 0:
        raise ConfigError("beam: the focus has no saddle (no anti-trapping direction in the focal "
                          "plane), so there is no rotation threshold Omega_c")
    ratios = np.linspace(low_ratio, high_ratio, n_scan)
    stable = np.array([_growth(model, r * reference) < 0 for r in ratios])
    if not stable[-1]:
        return math.nan
    unstable = np.nonzero(~stable)[0]
    if unstable.size == 0:
        return math.nan
    lo, hi = ratios[unstable[-1]] * reference, ratios[unstable[-1] + 1] * reference
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if _growth(model, mid) < 0 else (mid, hi)
    return 0.5 * (lo + hi)
