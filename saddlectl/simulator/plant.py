"""Plant right-hand sides, noise strengths and initial conditions, all from the one symbolic model."""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np
from scipy import constants as sc

from saddlectl.errors import ConfigError
from saddlectl.physics.field import BeamSpec, ModeSpec
from saddlectl.symbolic.casadi_model import (
    ForceParameters,
    SymbolicModel,
    lab_dynamics_expression,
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
              "damping_rate_per_s")


class PlantFunction(ca.Function):
    """A plant right-hand side ``(s, theta, f) -> ds/dt`` with the setup's numbers as constants.

    It also carries :attr:`parametric`, the same right-hand side ``(s, theta, f, p) -> ds/dt`` with
    every number of the setup in the vector ``p`` (:data:`PARAMETERS`, the mode amplitudes,
    s_eq for the linear plant), and :attr:`parameters`, this setup's ``p``. The parametric function
    depends only on the plant kind, the (p, l) of the modes and whether the scattering force is on,
    so one compiled stepper serves every setup that shares those.
    """

    parametric: ca.Function
    parameters: np.ndarray


@functools.cache
def parametric_plant_function(plant: str, modes: tuple[tuple[int, int], ...],
                              scattering: bool) -> ca.Function:
    """``(s, theta, f, p) -> ds/dt`` of a plant kind for modes (p, l), numbers in ``p``.

    Built from the one field expression with symbolic numbers (see :class:`PlantFunction`);
    ``cse`` on (common-subexpression elimination shortens the generated kernels).
    """
    n_par = len(PARAMETERS) + 2 * len(modes) + (6 if plant == "linear" else 0)
    par = ca.SX.sym("p", n_par)
    power, waist, wavelength, re_alpha, sigma_ext, mass, gamma = (par[i] for i in range(7))
    amps = [_Amplitude(par[7 + 2 * i], par[8 + 2 * i]) for i in range(len(modes))]
    beam = _ParametricBeam(tuple(ModeSpec(p, l, a) for (p, l), a in zip(modes, amps, strict=True)),
                           waist_m=waist, wavelength_m=wavelength, power_W=power)
    params = ForceParameters(re_alpha, sigma_ext, mass, gamma, scattering)
    s = ca.SX.sym("s", 6)
    theta = ca.SX.sym("theta")
    f = ca.SX.sym("f", 3)
    rhs = lab_dynamics_expression(beam, params, s, theta, f)
    if plant == "linear":
        s_eq = par[n_par - 6:]
        jac = ca.substitute(ca.jacobian(rhs, s), ca.vertcat(s, f), ca.vertcat(s_eq, ca.DM.zeros(3)))
        rhs = jac @ (s - s_eq) + ca.jacobian(rhs, f) @ f
    return ca.Function(f"{plant}_lab_dynamics_parametric", [s, theta, f, par], [rhs],
                       ["s", "theta", "f", "p"], ["ds"], {"cse": True})


def plant_parameters(model, plant: str) -> np.ndarray:
    """The parameter vector ``p`` of :func:`parametric_plant_function` for ``model``."""
    beam, fp = model.beam, model.force_parameters
    values = [beam.power_W, beam.waist_m, beam.wavelength_m, fp.re_alpha, fp.sigma_ext,
              fp.mass_kg, fp.damping_rate_per_s]
    for mode in beam.modes:
        values += [complex(mode.amplitude).real, complex(mode.amplitude).imag]
    if plant == "linear":
        values += list(model.equilibrium_state)
    return np.array(values, dtype=float)


def plant_function(model, plant: str) -> PlantFunction:
    """Lab-frame right-hand side ``(s, theta, force) -> ds/dt`` of the chosen plant.

    ``"full"``: the complete nonlinear optical force (gradient + scattering), gas drag.
    ``"linear"``: the same dynamics linearised about the equilibrium (0, 0, z_eq) for every saddle
    angle theta, J(theta) (s - s_eq) + B force, differentiated from the full model.
    The returned :class:`PlantFunction` also carries the parametric form used by the simulator.
    """
    if plant not in PLANTS:
        raise ConfigError(f"plant: got {plant!r}, expected one of {', '.join(PLANTS)}")
    modes = tuple((m.p, m.l) for m in model.beam.modes)
    parametric = parametric_plant_function(plant, modes, bool(model.force_parameters.scattering))
    values = plant_parameters(model, plant)
    s = ca.SX.sym("s", 6)
    theta = ca.SX.sym("theta")
    f = ca.SX.sym("f", 3)
    func = PlantFunction(f"{plant}_lab_dynamics", [s, theta, f],
                         [parametric(s, theta, f, ca.DM(values))], ["s", "theta", "f"], ["ds"],
                         {"cse": True})
    func.parametric = parametric
    func.parameters = values
    return func


def gaussian_tweezer_frequencies(model) -> np.ndarray:
    """(omega_x, omega_y, omega_z) [rad/s] of a Gaussian (LG00) tweezer of the same power and waist.

    From the Hessian of the LG00 intensity at the focus (same symbolic model), as used for the
    paper's appendix initial conditions.
    """
    gaussian = BeamSpec((ModeSpec(0, 0, 1.0),), model.beam.waist_m, model.beam.wavelength_m,
                        model.beam.power_W)
    hessian = np.asarray(SymbolicModel(gaussian, model.force_parameters).intensity_hessian(
        [0.0, 0.0, 0.0], 0.0))
    stiffness = -model.alpha.real / (2 * sc.c * sc.epsilon_0 * model.mass_kg) * np.diag(hessian)
    return np.sqrt(stiffness)


def thermal_initial_states(model, rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 6) lab states: thermal state of the Gaussian tweezer of the same power, centred at z_eq.

    Positions ~ N(0, k_B T / (m omega_h^2)) per axis about (0, 0, z_eq), velocities
    ~ N(0, k_B T / m) (the paper's appendix uses one standard deviation of this state).
    """
    kt_m = sc.k * model.temperature_K / model.mass_kg
    sigma_r = np.sqrt(kt_m) / gaussian_tweezer_frequencies(model)
    states = np.empty((n, 6))
    states[:, :3] = model.equilibrium_state[:3] + rng.normal(size=(n, 3)) * sigma_r
    states[:, 3:] = rng.normal(size=(n, 3)) * math.sqrt(kt_m)
    return states
