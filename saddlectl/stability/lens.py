"""A real lens against the paraxial model: the focus's shape, its thresholds and its feasibility window.

For a :class:`~saddlectl.model.TrapModel` with the vectorial focus
(:mod:`saddlectl.physics.vectorial_field`), :func:`lens_point` gives the aperture transmission,
the orientation-averaged focal frequencies (omega_x^2 > 0: anti-trapping along x', the saddle),
the closed-form Omega_c of that average shape, the axial equilibrium, and for a linear
polarisation (whose focus changes shape as it turns: a modulation at 2 Omega in the rotating
frame) the exact Floquet threshold (:func:`~saddlectl.stability.threshold.omega_c_floquet`) and the
Floquet growth rate over a range of Omega / Omega_c. :func:`saddle_limit` interpolates the filling
factor where the saddle ends, :func:`paraxial_reference` gives the paraxial model's focal
frequencies and Omega_c as the reference, and :func:`setup_lens_window` evaluates the lens's feasibility
window (:func:`saddlectl.physics.lens_window.lens_window`) for a setup's beam, lens and particle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from saddlectl.config.loading import validate_setup
from saddlectl.errors import PointStatus, SaddlectlError
from saddlectl.model import TrapModel
from saddlectl.physics import particle
from saddlectl.physics.field import beam_spec
from saddlectl.physics.focusing import lens_of
from saddlectl.physics.lens_window import LensWindow, lens_window
from saddlectl.stability.lab_frame import lab_frame_system
from saddlectl.stability.threshold import omega_c_floquet

__all__ = ["LensPoint", "lens_point", "paraxial_reference", "saddle_limit", "setup_lens_window"]


@dataclass(frozen=True)
class LensPoint:
    """The focus of one lens, polarisation and filling factor (the result of :func:`lens_point`).

    Attributes
    ----------
    transmission : float
        Power at the focus / power in the pupil [1] (1 for the paraxial model: no aperture).
    omega_rad_s : tuple of float
        Orientation-averaged focal frequencies along x', y', z [rad/s], signed: negative where the
        curvature traps (x' negative: no saddle).
    omega_x2 : float
        Anti-trapping curvature omega_x^2 [rad^2/s^2].
    z_eq_m : float
        Axial equilibrium [m] (NaN: none).
    omega_c_rad_s : float
        Closed-form Omega_c of the average shape [rad/s].
    omega_c_floquet_rad_s : float
        Floquet threshold [rad/s] (the closed form for a rigid, circular focus; NaN without a
        saddle or without the Floquet analysis).
    growth_per_s : tuple of float
        Floquet growth rate at each Omega / Omega_c asked for [1/s] (NaN when not computed).
    status : str
        A :class:`~saddlectl.errors.PointStatus` text (``"failed: no axial equilibrium: ..."``).
    """

    transmission: float
    omega_rad_s: tuple[float, float, float]
    omega_x2: float
    z_eq_m: float
    omega_c_rad_s: float
    omega_c_floquet_rad_s: float
    growth_per_s: tuple[float, ...]
    status: str

    @classmethod
    def failed(cls, message: str, n_ratios: int) -> LensPoint:
        """A point whose model could not be built: NaN everywhere, ``"failed: <message>"``."""
        return cls(math.nan, (math.nan,) * 3, math.nan, math.nan, math.nan, math.nan,
                   (math.nan,) * n_ratios, PointStatus.FAILED.describe(message))


def lens_point(model, *, omega_ratios=(), floquet: bool = True) -> LensPoint:
    """Shape, thresholds and Floquet growth rates of one focus.

    Parameters
    ----------
    model : TrapModel
        The setup (any focusing model; meant for the vectorial one).
    omega_ratios : sequence of float
        Omega / Omega_c (average shape) of the Floquet growth rates [1].
    floquet : bool
        Compute the Floquet threshold and growth rates of a non-rigid (linear polarisation) focus.

    Returns
    -------
    LensPoint
        With NaN and a failed status for what could not be computed (a setup error, no axial
        equilibrium); never raises for the point's physics.
    """
    ratios = tuple(float(r) for r in omega_ratios)
    out = {"transmission": math.nan, "omega_rad_s": (math.nan,) * 3, "omega_x2": math.nan,
           "z_eq_m": math.nan, "omega_c_rad_s": math.nan, "omega_c_floquet_rad_s": math.nan,
           "growth_per_s": (math.nan,) * len(ratios), "status": PointStatus.OK.describe()}
    try:
        stiffness = model.focal_stiffness()
        out["transmission"] = getattr(model.beam, "transmission", 1.0)  # paraxial: no aperture
        out["omega_x2"] = float(stiffness[0])
        out["omega_rad_s"] = tuple(math.copysign(math.sqrt(abs(w2)), w2) for w2 in stiffness)
        omega_c = model.omega_c_closed_form()
        out["omega_c_rad_s"] = omega_c
        problem = model.axial_equilibrium_problem()
        if problem is not None:
            out["status"] = f"failed: no axial equilibrium: {problem}"
            return LensPoint(**out)
        out["z_eq_m"] = model.z_eq_m
        if omega_c > 0 and floquet and not model.rigid:
            out["omega_c_floquet_rad_s"] = omega_c_floquet(model, rtol=1e-5)
            out["growth_per_s"] = tuple(
                float(lab_frame_system(model, r * omega_c, frame="lab").floquet().growth_rate_per_s)
                for r in ratios)
        elif omega_c > 0:
            out["omega_c_floquet_rad_s"] = omega_c  # rigid (circular): the same shape at every angle
    except (SaddlectlError, ArithmeticError) as exc:
        out["status"] = PointStatus.FAILED.describe(str(exc).splitlines()[0])
    return LensPoint(**out)


def saddle_limit(filling_factors, omega_x2) -> float:
    """Largest filling factor [1] below which omega_x^2 > 0 (the saddle exists), interpolated.

    Parameters
    ----------
    filling_factors : array_like (n,)
        Increasing filling factors f0 = w_pupil / (f NA) [1].
    omega_x2 : array_like (n,)
        The anti-trapping curvature at each [rad^2/s^2] (NaN points are skipped).

    Returns
    -------
    float
        The first downward zero crossing, linearly interpolated; inf if every finite point has a
        saddle, NaN if there is no finite point or none crossing.
    """
    f0s, wx2 = np.asarray(filling_factors, float), np.asarray(omega_x2, float)
    ok = np.isfinite(wx2)
    f, w = f0s[ok], wx2[ok]
    for i in range(1, f.size):
        if w[i - 1] > 0 >= w[i]:
            return float(f[i - 1] + (f[i] - f[i - 1]) * w[i - 1] / (w[i - 1] - w[i]))
    return math.inf if f.size and np.all(w > 0) else math.nan


def setup_lens_window(setup) -> LensWindow:
    """The feasibility window of a setup's lens, beam and particle.

    Parameters
    ----------
    setup : Setup
        A validated setup (its ``laser.numerical_aperture`` and ``beam.focusing`` are the lens).

    Returns
    -------
    LensWindow
        :func:`saddlectl.physics.lens_window.lens_window` with the particle's polarisability and
        extinction cross section at the laser wavelength.
    """
    p = setup.particle
    n = complex(p.refractive_index, p.extinction_coefficient)
    alpha = particle.POLARIZABILITIES[p.polarizability](p.radius, n, setup.laser.wavelength)
    return lens_window(beam_spec(setup), lens_of(setup), re_alpha=alpha.real,
                       sigma_ext_m2=particle.extinction_cross_section(alpha, setup.laser.wavelength))


def paraxial_reference(setup) -> tuple[list[float], float]:
    """The paraxial LG model of a setup's beam (gradient force only): the reference of a real lens.

    Parameters
    ----------
    setup : Setup
        A validated setup (any focusing model).

    Returns
    -------
    omega_rad_s : list of float
        Focal frequencies along x', y', z [rad/s] (moduli).
    omega_c_rad_s : float
        Closed-form Omega_c [rad/s].
    """
    reference = TrapModel(validate_setup(setup.model_dump(mode="json"), {
        "forces.scattering": False, "beam.focusing.model": "paraxial"}, notify=False))
    return ([math.sqrt(abs(w2)) for w2 in reference.focal_stiffness()],
            reference.omega_c_closed_form())
