"""The lab-frame linearisation of the saddle in the saddle angle theta: J(theta, p) = J0 + p dJ(theta).

The ideal rotating saddle has a rotating-frame shortcut: in the frame turning with the pattern the
linearization is constant. The setup options below have none; the lab-frame Jacobian built here is
what the Floquet analysis (:mod:`saddlectl.stability.lab_frame`), the sampled plants
(:mod:`saddlectl.linear.sampled`) and the linear-Gaussian model (:mod:`saddlectl.linear.gaussian`)
take:

* **Lab-fixed ellipticity** of the focal spot, ``beam.ellipticity`` = ``e`` =
  ``(w0x - w0y) / (w0x + w0y)`` at constant area ``w0x w0y = w0^2``: the whole beam (all LG
  components, as from the focusing of a linearly polarised beam or from astigmatism of the common
  optics) is stretched along the lab axes, ``U_e(x, y, z) = U(x / s_x, y / s_y, z) / sqrt(s_x s_y)``
  with ``s_x = sqrt((1 + e) / (1 - e)) = 1 / s_y``. The paraxial optical force then transforms
  exactly as ``F_e(r, theta) = D^-1 F(D^-1 r, theta) / (s_x s_y)``, ``D = diag(s_x, s_y, 1)``, for
  the gradient part (chain rule on the intensity) *and* the scattering part (the transverse
  Poynting vector ``(P/k) Im(U* grad U)`` picks up the same ``D^-1``), so it is built by composing
  the model's CasADi ``optical_force`` with scaled coordinates, nothing re-typed. The Rayleigh range
  is kept (exact for the transverse curvatures at the focus; an approximation of a truly
  astigmatic beam away from it). The ellipse's orientation is irrelevant for stability (rotating
  it is a time shift of the rotating pattern), so only the axes x, y are offered.
* **Power modulation** ``P(t) = P (1 + eta cos(nu_P t))``: the optical force is linear in P, so it
  is scaled by ``p(t) = 1 + eta cos(nu_P t)``; the equilibrium does not move.

The equilibrium ``(0, 0, z_eq)`` (with the scattering force) is the same for every ``theta``,
ellipticity and power (checked numerically when the model is built). The lab-frame Jacobian is
``A(t) = J0 + p(t) dJ(theta(t); e)``, ``dJ`` being the optical part. ``dJ`` is a trigonometric
polynomial in ``theta`` (degree 2 for the saddle: the axis Hessian of ``|U|^2`` only couples
``|l| <= 2``); it is sampled on 16 angles with CasADi, represented by its Fourier series
(:class:`JacobianSeries`) and checked against direct evaluation, so that a Floquet map or a sampled
plant never calls CasADi in its inner loop.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from saddlectl.errors import ConfigError, SolverError
from saddlectl.symbolic.casadi_model import perturbed_optical_force

__all__ = ["JacobianSeries", "LabLinearization", "linearization", "modified_lab_dynamics"]

_N_THETA = 16  # angles sampled for the Fourier series of dJ(theta)
_SERIES_RTOL = 1e-10  # relative agreement required between the series and CasADi


# ------------------------------------------------------------------------------- symbolic pieces
def modified_lab_dynamics(model) -> ca.Function:
    """Lab-frame dynamics with a lab-fixed ellipticity and a power scale, from the model's functions.

    ``(s, theta, f, power_scale, ellipticity) -> ds/dt``: the model's ``lab_dynamics`` with the
    optical force replaced by ``power_scale * D^-1 F(D^-1 r, theta) / (s_x s_y)`` (see the module
    docstring; the one formula is :func:`saddlectl.symbolic.casadi_model.perturbed_optical_force`),
    i.e. ``lab_dynamics(s, theta, f + F_e - F)``; identical to ``lab_dynamics`` at
    ``power_scale = 1, ellipticity = 0``.

    Parameters
    ----------
    model : TrapModel

    Returns
    -------
    casadi.Function
        Inputs ``s`` (6) [m, m/s], ``theta`` [rad], ``f`` (3) [N] lab-frame external force,
        ``power_scale`` [1], ``ellipticity`` [1]; output ``ds`` (6) [m/s, m/s^2].
    """
    return _modified_lab_dynamics(model.symbolic)


@functools.lru_cache(maxsize=16)
def _modified_lab_dynamics(symbolic) -> ca.Function:
    s = ca.SX.sym("s", 6)
    theta = ca.SX.sym("theta")
    f = ca.SX.sym("f", 3)
    p = ca.SX.sym("power_scale")
    e = ca.SX.sym("ellipticity")
    r = s[:3]
    force = symbolic.optical_force(r, theta)
    force_e = perturbed_optical_force(symbolic.optical_force, r, theta, power_scale=p, ellipticity=e)
    rhs = symbolic.lab_dynamics(s, theta, f + force_e - force)
    return ca.Function("modified_lab_dynamics", [s, theta, f, p, e], [rhs],
                       ["s", "theta", "f", "power_scale", "ellipticity"], ["ds"])


@dataclass(frozen=True, eq=False)
class JacobianSeries:
    """Lab-frame Jacobian at the equilibrium, ``J(theta, p) = J0 + p dJ(theta)``, as a Fourier series.

    Attributes
    ----------
    ellipticity : float
        The ellipticity it was built for (dimensionless).
    base : ndarray (6, 6)
        ``J0``: kinematics and gas drag [1, 1/s].
    harmonics : ndarray of int (h,)
        Harmonic orders ``m`` present in ``dJ`` (``0`` and ``2`` for the saddle).
    cos, sin : ndarray (h, 6, 6)
        ``dJ(theta) = sum_m cos[m] cos(m theta) + sin[m] sin(m theta)`` [1/s^2 in the position block].
    theta_period_rad : float
        Smallest angular period of ``dJ`` [rad] (``pi`` for the saddle; ``inf`` if constant).
    rate_scale_rad_s : float
        ``omega_s = sqrt(max |d a / d r|)`` [rad/s] at ``theta = 0``, the trap's largest rate.
    """

    ellipticity: float
    base: np.ndarray
    harmonics: np.ndarray
    cos: np.ndarray
    sin: np.ndarray
    theta_period_rad: float
    rate_scale_rad_s: float = math.nan

    def optical(self, theta_rad) -> np.ndarray:
        """``dJ(theta_rad)`` for an array of angles [rad], shape ``(*theta_rad.shape, 6, 6)``."""
        theta_rad = np.asarray(theta_rad, float)
        angles = theta_rad[..., None] * self.harmonics
        return (np.einsum("...h,hij->...ij", np.cos(angles), self.cos)
                + np.einsum("...h,hij->...ij", np.sin(angles), self.sin))

    def __call__(self, theta, power_scale=1.0) -> np.ndarray:
        """``J(theta, p) = J0 + p dJ(theta)``, shape ``(*theta.shape, 6, 6)``."""
        theta = np.asarray(theta, float)
        p = np.broadcast_to(np.asarray(power_scale, float), theta.shape)
        return self.base + p[..., None, None] * self.optical(theta)



class LabLinearization:
    """Lab-frame linearization of one :class:`~saddlectl.model.TrapModel` at its on-axis equilibrium.

    Builds the CasADi Jacobian ``(theta, power_scale, ellipticity) -> d(ds/dt)/ds`` of
    :func:`modified_lab_dynamics` once, and caches a :class:`JacobianSeries` per ellipticity.

    Parameters
    ----------
    model : TrapModel
    """

    def __init__(self, model):
        self.model = model
        self.damping_rate_per_s = model.damping_rate_per_s
        self.state = np.asarray(model.equilibrium_state, float)
        dyn = modified_lab_dynamics(model)
        s = ca.SX.sym("s", 6)
        theta = ca.SX.sym("theta")
        p = ca.SX.sym("power_scale")
        e = ca.SX.sym("ellipticity")
        rhs = dyn(s, theta, ca.DM.zeros(3), p, e)
        jac = ca.substitute(ca.jacobian(rhs, s), s, ca.DM(self.state))
        self.jacobian = ca.Function("lab_jacobian", [theta, p, e], [jac],
                                    ["theta", "power_scale", "ellipticity"], ["A"])
        self.rhs_at_equilibrium = ca.Function(
            "rhs_at_equilibrium", [theta, p, e], [ca.substitute(rhs, s, ca.DM(self.state))],
            ["theta", "power_scale", "ellipticity"], ["ds"])
        self._series: dict[float, JacobianSeries] = {}

    def _evaluate(self, thetas: np.ndarray, p: float, e: float) -> np.ndarray:
        n = thetas.size
        out = self.jacobian.map(n)(ca.DM(thetas.reshape(1, n)), p, e)
        return np.array(out, dtype=float).reshape(6, n, 6).transpose(1, 0, 2)

    def series(self, ellipticity: float = 0.0) -> JacobianSeries:
        """The :class:`JacobianSeries` at one ellipticity (cached).

        Raises
        ------
        ConfigError
            ``|ellipticity| >= 1``.
        SolverError
            The on-axis point is not an equilibrium for every angle, or ``dJ(theta)`` is not
            represented by its 16-angle Fourier series to 1e-10 (relative).
        """
        e = float(ellipticity)
        if not math.isfinite(e) or abs(e) >= 1:
            raise ConfigError(f"beam.ellipticity: got {ellipticity!r}, expected a value in (-1, 1)")
        cached = self._series.get(e)
        if cached is not None:
            return cached
        thetas = 2 * math.pi * np.arange(_N_THETA) / _N_THETA
        base = self._evaluate(np.zeros(1), 0.0, e)[0]
        samples = self._evaluate(thetas, 1.0, e) - base
        scale = float(np.max(np.abs(samples)))
        if scale == 0.0:
            raise SolverError("the optical force has no gradient at the equilibrium")
        # the equilibrium must not move with theta: ds/dt = 0 there for every angle
        rhs = np.array(self.rhs_at_equilibrium.map(_N_THETA)(ca.DM(thetas.reshape(1, -1)), 1.0, e))
        length = self.model.beam.waist_m
        if not getattr(self.model, "rigid", True):
            # a focus that changes shape as it turns: its axial force at z_eq (the angle average's
            # root) oscillates at 2 Omega; that drive is left out of the linearization
            rhs[5] = 0.0
        if np.max(np.abs(rhs)) > 1e-8 * scale * length:
            raise SolverError(
                "the on-axis point (0, 0, z_eq) is not an equilibrium for every saddle angle "
                f"(acceleration up to {np.max(np.abs(rhs)):.3g} m/s^2); the lab-frame Floquet "
                "analysis needs a beam whose transverse force vanishes on the axis")
        coeffs = np.fft.rfft(samples, axis=0) / _N_THETA
        magnitude = np.max(np.abs(coeffs), axis=(1, 2))
        present = np.nonzero(magnitude > 1e-13 * scale)[0]
        if present.size and present[-1] >= _N_THETA // 2:
            raise SolverError(f"dJ(theta) has harmonics beyond {_N_THETA // 2 - 1}; the Fourier "
                              "series of the lab-frame Jacobian would alias")
        weight = np.where(present == 0, 1.0, 2.0)[:, None, None]
        series = JacobianSeries(
            ellipticity=e, base=base, harmonics=present.astype(float),
            cos=weight * coeffs[present].real, sin=-weight * coeffs[present].imag,
            theta_period_rad=(2 * math.pi / math.gcd(*present[present > 0].tolist())
                              if np.any(present > 0) else math.inf),
            rate_scale_rad_s=math.sqrt(float(np.max(np.abs(samples[0][3:, :3])))))
        check = np.array([0.1234, 1.7, 2.9, 4.4, 5.81])
        direct = self._evaluate(check, 1.0, e) - base
        error = float(np.max(np.abs(series.optical(check) - direct)))
        if error > _SERIES_RTOL * scale:
            raise SolverError(f"the Fourier series of the lab-frame Jacobian misses it by "
                              f"{error / scale:.2g} (relative); the beam has too many harmonics")
        self._series[e] = series
        return series


@functools.lru_cache(maxsize=8)
def _cached_linearization(model) -> LabLinearization:
    return LabLinearization(model)


def linearization(model) -> LabLinearization:
    """The (cached) :class:`LabLinearization` of a model."""
    return _cached_linearization(model)

