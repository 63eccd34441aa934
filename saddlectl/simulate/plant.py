"""Plant right-hand sides, noise strengths and initial conditions, all from the one symbolic model."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
from scipy import constants as sc

from saddlectl.errors import ConfigError
from saddlectl.physics import noise
from saddlectl.physics.field import BeamSpec, ModeSpec
from saddlectl.symbolic.casadi_model import SymbolicModel

PLANTS = ("full", "linear")


def plant_function(model, plant: str) -> ca.Function:
    """Lab-frame right-hand side ``(s, theta, force) -> ds/dt`` of the chosen plant.

    ``"full"``: the complete nonlinear optical force (gradient + scattering), gas drag.
    ``"linear"``: the same dynamics linearised about the equilibrium (0, 0, z_eq) for every saddle
    angle theta, J(theta) (s - s_eq) + B force, differentiated from the full model.
    """
    if plant not in PLANTS:
        raise ConfigError(f"plant: got {plant!r}, expected one of {', '.join(PLANTS)}")
    s = ca.SX.sym("s", 6)
    theta = ca.SX.sym("theta")
    f = ca.SX.sym("f", 3)
    rhs = model.symbolic.lab_dynamics(s, theta, f)
    if plant == "linear":
        s_eq = ca.DM(model.equilibrium_state)
        jac = ca.substitute(ca.jacobian(rhs, s), ca.vertcat(s, f),
                            ca.vertcat(s_eq, ca.DM.zeros(3)))
        rhs = jac @ (s - s_eq) + ca.jacobian(rhs, f) @ f
    # common-subexpression elimination shortens the generated kernels by about a quarter
    return ca.Function(f"{plant}_lab_dynamics", [s, theta, f], [rhs], ["s", "theta", "f"], ["ds"],
                       {"cse": True})


def equilibrium_intensity(model) -> float:
    """Intensity [W/m^2] at the equilibrium point."""
    return float(model.symbolic.intensity(model.equilibrium_state[:3], 0.0))


def recoil_force_psd(model) -> np.ndarray:
    """Two-sided photon-recoil force PSD [N^2 s] per lab axis at the equilibrium intensity."""
    scattered = model.sigma_scat_m2 * equilibrium_intensity(model)
    return np.array(noise.recoil_force_psd(scattered, model.beam.wavelength_m,
                                           model.setup.laser.polarization))


def force_noise_psd(model, recoil: bool | None = None) -> np.ndarray:
    """Two-sided white force PSD [N^2 s] per lab axis: thermal, plus recoil if enabled.

    ``recoil=None`` follows the setup's ``forces.photon_recoil``. The recoil term is evaluated at
    the equilibrium intensity (the particle stays near it when trapped).
    """
    thermal = noise.thermal_force_psd(model.mass_kg, model.damping_rate_per_s, model.temperature_K)
    use_recoil = model.setup.forces.photon_recoil if recoil is None else recoil
    return thermal + (recoil_force_psd(model) if use_recoil else 0.0)


def imprecision_psd(model) -> np.ndarray:
    """Two-sided position imprecision PSD [m^2 s] per lab axis from the detection efficiencies.

    S_imp,i = hbar^2 / (4 eta_i S_ba,i): a detector of efficiency eta_i sits a factor 1/eta_i above
    the Heisenberg limit S_imp S_ba = hbar^2/4 of a continuous position measurement (two-sided
    PSDs; Clerk et al., Rev. Mod. Phys. 82, 1155 (2010), Sec. IV; Tebbenjohanns et al., PRL 124,
    013603 (2020)), the backaction S_ba,i being the photon-recoil force PSD along i
    (:func:`recoil_force_psd`).
    """
    detection = model.setup.detection
    if detection is None:
        raise ConfigError("detection: the setup has no detection section (efficiency x, y, z)")
    eta = np.array(detection.efficiency.as_tuple())
    return sc.hbar**2 / (4.0 * eta * recoil_force_psd(model))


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
