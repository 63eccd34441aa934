"""Plant right-hand sides, noise strengths and initial conditions, all from the one symbolic model."""

from __future__ import annotations

import functools
import math
from collections import OrderedDict

import casadi as ca
import numpy as np
from scipy import constants as sc

from saddlectl.errors import ConfigError
from saddlectl.physics.field import BeamSpec, ModeSpec
from saddlectl.physics.focusing import is_vectorial
from saddlectl.simulator.force_surrogate import (
    ForceSurrogate,
    fit_force_surrogate,
    linear_force_surrogate,
    monomial_exponents,
    surrogate_force_expression,
)
from saddlectl.symbolic.casadi_model import (
    ForceParameters,
    lab_dynamics_expression,
    perturbed_optical_force,
)

PLANTS = ("full", "linear")


class _Amplitude:
    """A mode amplitude as two SX symbols, for the parametric beam."""

    def __init__(self, real, imag):
        self.real, self.imag = real, imag


class _ParametricBeam(BeamSpec):
    """A :class:`BeamSpec` whose numbers are SX symbols (the field code is backend-generic)."""

    @property
    def norm(self):
        combined: dict[tuple[int, int], tuple] = {}
        for mode in self.modes:
            re, im = combined.get((mode.p, mode.l), (0, 0))
            combined[(mode.p, mode.l)] = (re + mode.amplitude.real, im + mode.amplitude.imag)
        return sum(re**2 + im**2 for re, im in combined.values())


#: Scalar parameters of a parametric plant, in the order of its parameter vector; then the real
#: and imaginary part of each mode's amplitude, and (linear plant) the 6 entries of s_eq.
PARAMETERS = ("power_W", "waist_m", "wavelength_m", "re_alpha", "sigma_ext", "mass_kg",
              "damping_rate_per_s", "ellipticity")

#: The time inputs ``u`` of a plant, in order: saddle angle [rad], power scale P(t) / P [1],
#: transverse beam offset (pointing) dx, dy [m] in the lab frame.
INPUTS = ("theta_rad", "power_scale", "dx_m", "dy_m")


class PlantFunction(ca.Function):
    """A plant right-hand side ``(s, u, f) -> ds/dt`` with the setup's numbers as constants.

    ``u`` holds the time inputs :data:`INPUTS` (theta [rad], power scale [1], beam offset dx, dy
    [m]). It also carries :attr:`parametric`, the same right-hand side ``(s, u, f, p) -> ds/dt``
    with every number of the setup in the vector ``p`` (:data:`PARAMETERS` including the
    ellipticity, the mode amplitudes, s_eq for the linear plant), and :attr:`parameters`, this
    setup's ``p``. The parametric function depends only on the plant kind, the (p, l) of the modes
    and whether the scattering force is on, so one compiled stepper serves every setup that
    shares those.
    """

    parametric: ca.Function
    parameters: np.ndarray
    #: the lab-fixed ellipticity [1] in ``parameters``
    ellipticity: float
    #: the vectorial field's force surrogate (:mod:`~saddlectl.simulator.force_surrogate`), or None
    surrogate: ForceSurrogate | None


def _input_symbols() -> ca.SX:
    return ca.vertcat(*(ca.SX.sym(name) for name in INPUTS))


@functools.cache
def parametric_plant_function(plant: str, modes: tuple[tuple[int, int], ...],
                              scattering: bool) -> ca.Function:
    """``(s, u, f, p) -> ds/dt`` of a plant kind for modes (p, l), numbers in ``p``.

    Built from the one field expression with symbolic numbers (see :class:`PlantFunction`), the
    optical force perturbed by the power scale, the ellipticity (``p``) and the beam offset
    (:func:`~saddlectl.symbolic.casadi_model.perturbed_optical_force`). The linear plant is the
    first-order expansion about s_eq and zero offset, exact in theta and the power scale:
    ``J_s(theta, P, e) (s - s_eq) + J_d(theta, P, e) (dx, dy) + B f``. ``cse`` on
    (common-subexpression elimination shortens the generated kernels).
    """
    n_scalar = len(PARAMETERS)
    n_par = n_scalar + 2 * len(modes) + (6 if plant == "linear" else 0)
    par = ca.SX.sym("p", n_par)
    power, waist, wavelength, re_alpha, sigma_ext, mass, gamma, ellipticity = (
        par[i] for i in range(n_scalar))
    amps = [_Amplitude(par[n_scalar + 2 * i], par[n_scalar + 1 + 2 * i]) for i in range(len(modes))]
    beam = _ParametricBeam(tuple(ModeSpec(p, l, a) for (p, l), a in zip(modes, amps, strict=True)),
                           waist_m=waist, wavelength_m=wavelength, power_W=power)
    params = ForceParameters(re_alpha, sigma_ext, mass, gamma, scattering)
    s = ca.SX.sym("s", 6)
    u = _input_symbols()
    f = ca.SX.sym("f", 3)
    offset = u[2:4]
    rhs = lab_dynamics_expression(beam, params, s, u[0], f, power_scale=u[1],
                                  ellipticity=ellipticity, offset_m=(offset[0], offset[1]))
    if plant == "linear":
        s_eq = par[n_par - 6:]
        at_eq = (ca.vertcat(s, offset, f), ca.vertcat(s_eq, ca.DM.zeros(5)))
        jac_s = ca.substitute(ca.jacobian(rhs, s), *at_eq)
        jac_d = ca.substitute(ca.jacobian(rhs, offset), *at_eq)
        rhs = jac_s @ (s - s_eq) + jac_d @ offset + ca.jacobian(rhs, f) @ f
    return ca.Function(f"{plant}_lab_dynamics_parametric", [s, u, f, par], [rhs],
                       ["s", "u", "f", "p"], ["ds"], {"cse": True})


def _ellipticity(model, ellipticity) -> float:
    value = model.setup.beam.ellipticity if ellipticity is None else ellipticity
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating) \
            or not math.isfinite(value) or abs(value) >= 1:
        raise ConfigError(f"ellipticity: got {value!r}, expected a number in (-1, 1)")
    return float(value)


def plant_parameters(model, plant: str, *, ellipticity: float | None = None) -> np.ndarray:
    """The parameter vector ``p`` of :func:`parametric_plant_function` for ``model``.

    ``ellipticity`` [1] overrides the setup's ``beam.ellipticity`` (``None``: the setup's).
    """
    beam, fp = model.beam, model.force_parameters
    values = [beam.power_W, beam.waist_m, beam.wavelength_m, fp.re_alpha, fp.sigma_ext,
              fp.mass_kg, fp.damping_rate_per_s, _ellipticity(model, ellipticity)]
    for mode in beam.modes:
        values += [complex(mode.amplitude).real, complex(mode.amplitude).imag]
    if plant == "linear":
        values += list(model.equilibrium_state)
    return np.array(values, dtype=float)


def plant_function(model, plant: str, *, ellipticity: float | None = None,
                   surrogate: ForceSurrogate | None = None) -> PlantFunction:
    """Lab-frame right-hand side ``(s, u, force) -> ds/dt`` of the chosen plant.

    ``u = (theta [rad], power scale [1], dx [m], dy [m])`` (:data:`INPUTS`).
    ``"full"``: the complete nonlinear optical force (gradient + scattering) with the power
    scale, the lab-fixed ellipticity and the beam offset
    (:func:`~saddlectl.symbolic.casadi_model.perturbed_optical_force`), gas drag.
    ``"linear"``: the same dynamics expanded to first order about the equilibrium (0, 0, z_eq) and
    zero offset for every saddle angle and power scale, J_s (s - s_eq) + J_d (dx, dy) + B force,
    differentiated from the full model (the equilibrium does not move with the power scale or the
    ellipticity: the force vanishes there and is linear in the power).
    ``ellipticity`` [1] overrides the setup's ``beam.ellipticity`` (``None``: the setup's).
    The returned :class:`PlantFunction` also carries the parametric form used by the simulator.

    The vectorial field (``beam.focusing.model: vectorial``, ~2000 plane waves) is simulated
    through a polynomial surrogate of its force, exact in theta
    (:mod:`~saddlectl.simulator.force_surrogate`): ``"full"`` uses ``surrogate`` (default
    :func:`~saddlectl.simulator.force_surrogate.fit_force_surrogate` of the model, degree 8 in
    the default region), ``"linear"`` the exact first-order expansion at z_eq (in the region of
    ``surrogate`` if given); the plant's :attr:`~PlantFunction.surrogate` holds it (its region is
    the simulator's escape test).

    The function is built once per (model, plant, ellipticity, surrogate) object and then returned
    again (10-20 ms of CasADi work per call otherwise): treat it as read-only.
    """
    if plant not in PLANTS:
        raise ConfigError(f"plant: got {plant!r}, expected one of {', '.join(PLANTS)}")
    e = _ellipticity(model, ellipticity)
    key = (id(model), plant, e, id(surrogate))
    cached = _PLANT_FUNCTIONS.get(key)
    # (the entry holds the model and the surrogate, so their ids are not reused while it lives)
    if cached is not None and cached[0] is model and cached[1] is surrogate:
        _PLANT_FUNCTIONS.move_to_end(key)
        return cached[2]
    func = _plant_function(model, plant, e, surrogate)
    _PLANT_FUNCTIONS[key] = (model, surrogate, func)
    while len(_PLANT_FUNCTIONS) > MAX_CACHED_PLANTS:
        _PLANT_FUNCTIONS.popitem(last=False)
    return func


#: the most plant functions kept by :func:`plant_function` (the least recently used go first)
MAX_CACHED_PLANTS = 32
_PLANT_FUNCTIONS: OrderedDict[tuple, tuple[object, ForceSurrogate | None, PlantFunction]] = OrderedDict()


def _plant_function(model, plant: str, e: float, surrogate: ForceSurrogate | None) -> PlantFunction:
    """A new :class:`PlantFunction` (see :func:`plant_function`)."""
    if is_vectorial(model.beam):
        region = None if surrogate is None else surrogate.semi_axes_m
        if plant == "linear":
            surrogate = linear_force_surrogate(model, semi_axes_m=region)
        elif surrogate is None:
            surrogate = fit_force_surrogate(model)
        degree = surrogate.degree
        parametric = parametric_surrogate_function(degree)
        fp = model.force_parameters
        values = np.concatenate([[fp.mass_kg, fp.damping_rate_per_s, e], surrogate.parameters()])
    else:
        if surrogate is not None:
            raise ConfigError("surrogate: only the vectorial field (beam.focusing.model: vectorial) "
                              "is simulated through a surrogate")
        modes = tuple((m.p, m.l) for m in model.beam.modes)
        parametric = parametric_plant_function(plant, modes, bool(model.force_parameters.scattering))
        values = plant_parameters(model, plant, ellipticity=e)
    s = ca.SX.sym("s", 6)
    u = _input_symbols()
    f = ca.SX.sym("f", 3)
    func = PlantFunction(f"{plant}_lab_dynamics", [s, u, f],
                         [parametric(s, u, f, ca.DM(values))], ["s", "u", "f"], ["ds"],
                         {"cse": True})
    func.parametric = parametric
    func.parameters = values
    func.ellipticity = e
    func.surrogate = surrogate
    return func


#: Scalar parameters of a surrogate plant, in the order of its parameter vector; then the
#: surrogate's own numbers (:meth:`~saddlectl.simulator.force_surrogate.ForceSurrogate.parameters`).
SURROGATE_PARAMETERS = ("mass_kg", "damping_rate_per_s", "ellipticity")


@functools.cache
def parametric_surrogate_function(degree: int) -> ca.Function:
    """``(s, u, f, p) -> ds/dt`` with the polynomial force surrogate of ``degree`` (numbers in ``p``).

    ``p`` = (mass [kg], damping rate [1/s], ellipticity [1], the surrogate's numbers); the force
    is the surrogate's, perturbed by the power scale, the ellipticity and the beam offset exactly as
    the exact force is (:func:`~saddlectl.symbolic.casadi_model.perturbed_optical_force`).
    """
    exponents = monomial_exponents(degree)
    n_par = len(SURROGATE_PARAMETERS) + 6 + 15 * exponents.shape[0]
    par = ca.SX.sym("p", n_par)
    mass, gamma, ellipticity = par[0], par[1], par[2]
    numbers = par[len(SURROGATE_PARAMETERS):]
    s = ca.SX.sym("s", 6)
    u = _input_symbols()
    f = ca.SX.sym("f", 3)

    def force(r, theta):
        return surrogate_force_expression(r, theta, numbers, exponents)

    optical = perturbed_optical_force(force, s[:3], u[0], power_scale=u[1], ellipticity=ellipticity,
                                      offset_m=(u[2], u[3]))
    rhs = ca.vertcat(s[3:], optical / mass - gamma * s[3:] + f / mass)
    return ca.Function(f"surrogate{degree}_lab_dynamics_parametric", [s, u, f, par], [rhs],
                       ["s", "u", "f", "p"], ["ds"], {"cse": True})


def thermal_initial_states(model, rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 6) lab states: thermal state of the Gaussian tweezer of the same power, centred at z_eq.

    Positions ~ N(0, k_B T / (m omega_h^2)) per axis about (0, 0, z_eq), velocities
    ~ N(0, k_B T / m) (the paper's appendix uses one standard deviation of this state).
    """
    kt_m = sc.k * model.temperature_K / model.mass_kg
    sigma_r = np.sqrt(kt_m) / model.gaussian_tweezer_frequencies_rad_s
    states = np.empty((n, 6))
    states[:, :3] = model.equilibrium_state[:3] + rng.normal(size=(n, 3)) * sigma_r
    states[:, 3:] = rng.normal(size=(n, 3)) * math.sqrt(kt_m)
    return states
