"""The CasADi model of the trap: intensity, optical force, lab- and rotating-frame dynamics.

Everything here is generated from the one field expression (in its factored form,
:func:`saddlectl.physics.field.superposition_factored`): the gradient force by automatic
differentiation of the intensity, the scattering force from the paraxial Poynting vector, the
rotating-frame dynamics by transforming the lab-frame ones, and the linearisations by
differentiating those.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy import constants as sc

from saddlectl.frames import rotation_casadi
from saddlectl.physics import vectorial_field
from saddlectl.physics.field import BeamSpec, superposition_factored
from saddlectl.physics.focusing import is_vectorial


@dataclass(frozen=True)
class ForceParameters:
    """Particle and medium parameters entering the equations of motion.

    Attributes
    ----------
    re_alpha : float
        Re(alpha) [F m^2] (SI polarisability).
    sigma_ext : float
        Extinction cross-section [m^2].
    mass_kg : float
        Particle mass [kg].
    damping_rate_per_s : float
        Gas damping rate gamma [1/s].
    scattering : bool
        Include the scattering force.
    """

    re_alpha: float
    sigma_ext: float
    mass_kg: float
    damping_rate_per_s: float
    scattering: bool = True


def _cross_z(omega, v) -> ca.SX:
    """(Omega z_hat) x v."""
    return ca.vertcat(-omega * v[1], omega * v[0], 0)


def optical_expressions(beam: BeamSpec, params: ForceParameters, r, theta) -> tuple:
    """SX expressions (I, S, F) of intensity, Poynting vector and optical force at r.

    A :class:`~saddlectl.physics.focusing.FocusedBeam` (the vectorial model) gives
    :func:`vectorial_expressions`; otherwise the paraxial expressions below.

    From :func:`~saddlectl.physics.field.superposition_factored`, U = V exp(i Phi): I = P |V|^2,
    S_perp = (P / k) Im(U* grad_perp U) = (P / k) (|V|^2 grad Phi + Im(V* grad V)), S_z = I
    (leading order), F = Re(alpha) / (2 c eps0) grad I + sigma_ext / c S, with grad I = 2 P
    (Re V grad Re V + Im V grad Im V). All gradients come from one Jacobian of (Re V, Im V, Phi)
    (automatic differentiation). The beam's and the parameters' numbers may be SX symbols.
    """
    if is_vectorial(beam):
        return vectorial_expressions(beam, params, r, theta)
    (re_v, im_v), phase = superposition_factored(beam, r[0], r[1], r[2], theta, ca)
    jac = ca.jacobian(ca.vertcat(re_v, im_v, phase), r)
    grad_re, grad_im, grad_phase = jac[0, :].T, jac[1, :].T, jac[2, :].T
    power = beam.power_W
    modulus2 = re_v**2 + im_v**2
    intensity = power * modulus2
    flow = power / beam.wavenumber_per_m * (modulus2 * grad_phase + re_v * grad_im
                                            - im_v * grad_re)
    poynting = ca.vertcat(flow[0], flow[1], intensity)
    force = params.re_alpha / (sc.c * sc.epsilon_0) * power * (re_v * grad_re + im_v * grad_im)
    if params.scattering:
        force = force + params.sigma_ext / sc.c * poynting
    return intensity, poynting, force


def vectorial_expressions(beam, params: ForceParameters, r, theta) -> tuple:
    """SX expressions (I, S, F) of a vectorial focus (:class:`~saddlectl.physics.focusing.FocusedBeam`).

    ``I = (c eps0 / 2) |E|^2`` [W/m^2] and ``S = Re(E x H*) / 2`` [W/m^2] from the same plane
    waves (:mod:`saddlectl.physics.vectorial_field`), ``F = Re(alpha) / (2 c eps0) grad I +
    sigma_ext / c S`` (the dipole's gradient force and the radiation pressure of the Poynting
    vector; the spin-curl part of the scattering force is not included).
    """
    waves = beam.waves
    intensity = vectorial_field.intensity_W_m2(r[0], r[1], r[2], theta, waves, ca)
    poynting = ca.vertcat(*vectorial_field.poynting(r[0], r[1], r[2], theta, waves, ca))
    force = params.re_alpha / (2 * sc.c * sc.epsilon_0) * ca.jacobian(intensity, r).T
    if params.scattering:
        force = force + params.sigma_ext / sc.c * poynting
    return intensity, poynting, force


def ellipse_scales(ellipticity) -> tuple:
    """(s_x, s_y) of a lab-fixed ellipticity e = (w0x - w0y) / (w0x + w0y) at constant area.

    ``s_x = sqrt((1 + e) / (1 - e))`` and ``s_y = 1 / s_x`` (dimensionless); ``e`` a number in
    (-1, 1) or an SX expression.
    """
    if isinstance(ellipticity, ca.SX | ca.MX):
        sx = ca.sqrt((1 + ellipticity) / (1 - ellipticity))
    else:
        sx = math.sqrt((1 + ellipticity) / (1 - ellipticity))
    return sx, 1 / sx


def _is_number(value, number: float) -> bool:
    """Whether ``value`` is a plain number equal to ``number`` (then an operation is left out)."""
    return isinstance(value, int | float | np.integer | np.floating) and value == number


def perturbed_optical_force(force, r, theta, *, power_scale=1.0, ellipticity=0.0,
                            offset_m=(0.0, 0.0)):
    """Optical force of the beam with a power scale, a lab-fixed ellipticity and a pointing offset.

    The one formula of these setup imperfections (used by the lab-frame stability analysis and by
    the simulator's plant)::

        F_pert(r, theta) = p D^-1 F(D^-1 (r - d), theta) / (s_x s_y),   d = (dx, dy, 0),

    ``D = diag(s_x, s_y, 1)`` with ``(s_x, s_y)`` from :func:`ellipse_scales`. The power scale
    ``p = P(t) / P`` multiplies the force (it is linear in the power); the ellipticity stretches
    the whole beam along the lab axes at constant area, which transforms the paraxial gradient
    *and* scattering forces exactly this way (see :mod:`saddlectl.stability.lab_frame`); the
    offset displaces the beam as a whole, transversally. Arguments that are plain numbers with
    their neutral values (1, 0, 0) leave their operation out, so ``F_pert`` is then ``F`` itself.

    Parameters
    ----------
    force : callable
        ``force(r, theta) -> F`` [N], a 3-vector, called once with an SX position (an expression of
        ``r`` and the offset): a CasADi Function such as :attr:`SymbolicModel.optical_force`, or a
        function that substitutes it into an expression.
    r : SX (3)
        Lab-frame position [m].
    theta : SX or float
        Saddle angle [rad].
    power_scale : SX or float
        ``p`` [1].
    ellipticity : SX or float
        ``e`` in (-1, 1) [1].
    offset_m : two SX or floats
        Transverse beam offset ``(dx, dy)`` [m] in the lab frame.

    Returns
    -------
    SX (3)
        The lab-frame force [N].
    """
    dx, dy = offset_m
    x = r[0] if _is_number(dx, 0.0) else r[0] - dx
    y = r[1] if _is_number(dy, 0.0) else r[1] - dy
    if _is_number(ellipticity, 0.0):
        base = force(ca.vertcat(x, y, r[2]), theta)
        return base if _is_number(power_scale, 1.0) else power_scale * base
    sx, sy = ellipse_scales(ellipticity)
    base = force(ca.vertcat(x / sx, y / sy, r[2]), theta)
    gain = power_scale / (sx * sy)
    return ca.vertcat(base[0] * (gain / sx), base[1] * (gain / sy), base[2] * gain)


def lab_dynamics_expression(beam: BeamSpec, params: ForceParameters, s, theta, f, *,
                            power_scale=1.0, ellipticity=0.0, offset_m=(0.0, 0.0)) -> ca.SX:
    """ds/dt of the lab state s = [r, v]: (v, F(r, theta) / m - gamma v + f / m) (SX).

    ``f`` is the external lab-frame force [N]; the beam's and the parameters' numbers may be SX
    symbols (see :func:`optical_expressions`). ``power_scale`` [1], ``ellipticity`` [1] and the
    transverse beam offset ``offset_m`` [m] replace F by the force of
    :func:`perturbed_optical_force` (numbers or SX; the defaults leave F unchanged).
    """
    pos, vel = s[:3], s[3:]

    point = ca.SX.sym("r", 3)  # the field's gradients need a symbolic position
    force_at_point = optical_expressions(beam, params, point, theta)[2]

    def optical_force(r, th):
        return ca.substitute(force_at_point, point, r)

    force = perturbed_optical_force(optical_force, pos, theta, power_scale=power_scale,
                                    ellipticity=ellipticity, offset_m=offset_m)
    acc = force / params.mass_kg - params.damping_rate_per_s * vel + f / params.mass_kg
    return ca.vertcat(vel, acc)


class SymbolicModel:
    """Named CasADi functions of one setup.

    Functions (all SI; states are ``[x, y, z, vx, vy, vz]``):

    ``intensity(r, theta) -> I`` [W/m^2]; ``poynting(r, theta) -> S`` [W/m^2] (paraxial, 3-vector);
    ``optical_force(r, theta) -> F`` [N] (gradient + scattering); ``lab_dynamics(s, theta, f) -> ds/dt``
    with lab-frame external force ``f`` [N]; ``rotating_dynamics(s', theta, Omega, f') -> ds'/dt`` in the
    frame rotating with the saddle at constant ``Omega`` [rad/s], ``theta`` being the frame's current
    angle (the dynamics do not depend on it for an ideal rotating pattern), ``f'`` the external
    force in rotating components; ``rotating_jacobians(s', theta, Omega) -> (A, B)`` the Jacobians of
    ``rotating_dynamics`` with respect to the state and the force.
    """

    def __init__(self, beam: BeamSpec, params: ForceParameters):
        self.beam = beam
        self.params = params
        r = ca.SX.sym("r", 3)
        theta = ca.SX.sym("theta")
        intensity, poynting, force = optical_expressions(beam, params, r, theta)
        self.intensity = ca.Function("intensity", [r, theta], [intensity], ["r", "theta"], ["I"])
        self.poynting = ca.Function("poynting", [r, theta], [poynting], ["r", "theta"], ["S"])
        self.optical_force = ca.Function("optical_force", [r, theta], [force], ["r", "theta"], ["F"])

        s = ca.SX.sym("s", 6)
        f = ca.SX.sym("f", 3)
        self.lab_dynamics = ca.Function("lab_dynamics", [s, theta, f],
                                        [lab_dynamics_expression(beam, params, s, theta, f)],
                                        ["s", "theta", "f"], ["ds"])

        # rotating frame: r = R r', v = R (v' + Omega x r'), a = R (a' + 2 Omega x v' + Omega x (Omega x r'))
        sp = ca.SX.sym("sp", 6)
        fp = ca.SX.sym("fp", 3)
        omega = ca.SX.sym("Omega")
        rot = rotation_casadi(theta)
        pos_p, vel_p = sp[:3], sp[3:]
        lab_state = ca.vertcat(rot @ pos_p, rot @ (vel_p + _cross_z(omega, pos_p)))
        acc_lab = self.lab_dynamics(lab_state, theta, rot @ fp)[3:]
        acc_p = (rot.T @ acc_lab - 2 * _cross_z(omega, vel_p)
                 - _cross_z(omega, _cross_z(omega, pos_p)))
        rhs_p = ca.vertcat(vel_p, acc_p)
        self.rotating_dynamics = ca.Function(
            "rotating_dynamics", [sp, theta, omega, fp], [rhs_p], ["s", "theta", "Omega", "f"],
            ["ds"])
        self.rotating_jacobians = ca.Function(
            "rotating_jacobians", [sp, theta, omega],
            [ca.substitute(ca.jacobian(rhs_p, sp), fp, ca.DM.zeros(3)),
             ca.substitute(ca.jacobian(rhs_p, fp), fp, ca.DM.zeros(3))],
            ["s", "theta", "Omega"], ["A", "B"])
        self.lab_jacobians = ca.Function(
            "lab_jacobians", [s, theta],
            [ca.substitute(ca.jacobian(self.lab_dynamics(s, theta, f), s), f, ca.DM.zeros(3)),
             ca.jacobian(self.lab_dynamics(s, theta, f), f)], ["s", "theta"], ["A", "B"])
        self.intensity_hessian = ca.Function(
            "intensity_hessian", [r, theta], [ca.hessian(intensity, r)[0]], ["r", "theta"], ["H"])

    def functions(self) -> dict[str, ca.Function]:
        """All named CasADi functions of the model."""
        names = ("intensity", "poynting", "optical_force", "lab_dynamics", "rotating_dynamics",
                 "rotating_jacobians", "lab_jacobians", "intensity_hessian")
        return {name: getattr(self, name) for name in names}

    def force(self, position_m, theta_rad: float = 0.0) -> np.ndarray:
        """Optical force [N] at one position [m] (numpy convenience)."""
        return np.asarray(self.optical_force(np.asarray(position_m, float), theta_rad)).ravel()


def lab_measurement_matrix() -> np.ndarray:
    """C (3 x 6): lab-frame position from the lab state [x, y, z, vx, vy, vz]."""
    return np.hstack([np.eye(3), np.zeros((3, 3))])


