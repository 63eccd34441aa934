"""Sampled LQG designs that minimise the quanta of the normal modes, and what they reach.

A design is named ``family/state_weight/input_weight``: the family is the periodic lab-frame
design (:func:`~saddlectl.control.sampled.design_periodic_lqg`) or the time-invariant
rotating-frame one at the same sample rate (:func:`~saddlectl.control.sampled.design_sampled_lti_lqg`);
the state weight ``occupation`` counts the quanta of the three modes
(:func:`~saddlectl.quantum.heating.occupation_weight` times hbar Omega) and ``energy`` is
:func:`~saddlectl.control.lqg.energy_weights`; the input weight is ``R = w / (m Omega^2) I``.
:func:`point_occupations` predicts, for each design at one setup, the occupation of each normal
mode from the exact closed-loop covariance on the periodic sampled plant (turned into the rotating
frame and averaged over the stored samples), beside the conditional-state floor that no feedback
goes below (:func:`~saddlectl.quantum.heating.conditional_occupations`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import constants as sc

from saddlectl.control import sampled
from saddlectl.errors import PointStatus, SaddlectlError
from saddlectl.frames import inverse_frame_transform
from saddlectl.quantum.heating import conditional_occupations, mode_heating_rates, occupation_weight
from saddlectl.quantum.normal_modes import normal_modes

__all__ = ["DESIGN_FAMILIES", "STATE_WEIGHTS", "PointOccupations", "axis_efficiencies",
           "design_names", "failure_line", "lowest_occupations", "lowest_total_design",
           "occupation_design", "point_occupations", "rotating_covariance"]

#: the sampled design families: periodic LQG and the LTI design run on the periodic plant
DESIGN_FAMILIES = ("periodic", "lti")
#: the state weights: the quanta of the normal modes, or the energy
STATE_WEIGHTS = ("occupation", "energy")


def design_names(families, state_weights, input_weights) -> list[str]:
    """``family/state_weight/input_weight`` of every combination (the order of the arguments)."""
    return [f"{f}/{s}/{w:g}" for f in families for s in state_weights for w in input_weights]


def axis_efficiencies(eta: float, setup_efficiencies, how: str) -> tuple[float, float, float]:
    """Detection efficiencies (x, y, z) for total efficiency ``eta``.

    ``how="equal"``: eta on every axis; ``"scaled"``: the setup's ratios,
    ``eta_i = eta * eta_i,setup / max(eta_setup)``.
    """
    if how == "equal":
        return (float(eta),) * 3
    ref = np.asarray(setup_efficiencies, float)
    return tuple(float(v) for v in eta * ref / ref.max())


def occupation_design(model, modes, omega_rad_s: float, sample_rate_hz: float, name: str):
    """The sampled LQG design of a name ``family/state_weight/input_weight`` (module docstring).

    Parameters
    ----------
    model : TrapModel
    modes : NormalModes
        The normal modes at ``omega_rad_s`` (for the ``occupation`` weight).
    omega_rad_s : float
        Rotation rate [rad/s].
    sample_rate_hz : float
        Controller sample rate [Hz].
    name : str

    Returns
    -------
    SampledLqgDesign
    """
    family, weight, w = name.split("/")
    q = None
    if weight == "occupation":  # hbar Omega per quantum: joules, comparable with energy_weights
        q = sc.hbar * omega_rad_s * occupation_weight(modes)
    r = float(w) * np.eye(3) / (model.mass_kg * omega_rad_s**2)
    build = sampled.design_periodic_lqg if family == "periodic" else sampled.design_sampled_lti_lqg
    return build(model, omega_rad_s, sample_rate_hz, Q=q, R=r)


def rotating_covariance(design) -> np.ndarray:
    """Predicted rotating-frame covariance of ``x' = (r', v')`` averaged over the stored samples."""
    t_inv = inverse_frame_transform(design.plant.thetas_rad, design.plant.omega_rad_s)
    return (t_inv @ design.state_covariance @ np.swapaxes(t_inv, 1, 2)).mean(axis=0)


@dataclass(frozen=True)
class PointOccupations:
    """What the designs reach at one setup (:func:`point_occupations`).

    Attributes
    ----------
    occupation : ndarray (n_designs, 3)
        Predicted occupation per design and normal mode (NaN for a design that failed).
    floor, weak_floor, weak_parameter : ndarray (3,)
        Conditional-state floor, its weak-measurement formula and the parameter of that formula.
    gas_heating : ndarray (3,)
        Gas heating rate per mode [quanta/s].
    status : str
        ``ok``, or which designs failed and why.
    """

    occupation: np.ndarray
    floor: np.ndarray
    weak_floor: np.ndarray
    weak_parameter: np.ndarray
    gas_heating: np.ndarray
    status: str


def point_occupations(model, omega_rad_s: float, sample_rate_hz: float, names) -> PointOccupations:
    """Occupations of the named designs and the floors at one setup.

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Rotation rate [rad/s].
    sample_rate_hz : float
        Controller sample rate [Hz].
    names : sequence of str
        Design names (module docstring).

    Returns
    -------
    PointOccupations

    Raises
    ------
    SaddlectlError, ArithmeticError, numpy.linalg.LinAlgError
        The setup has no normal modes or floor (a design that fails is recorded in ``status``).
    """
    from saddlectl.physics import noise

    modes = normal_modes(model, omega_rad_s)
    thermal = noise.thermal_force_psd(model.mass_kg, model.damping_rate_per_s, model.temperature_K)
    a, _ = model.rotating_frame_matrices(omega_rad_s)
    floor = conditional_occupations(
        modes, force_psd_N2_s=model.force_psd_two_sided,
        imprecision_psd_m2_s=model.imprecision_psd_two_sided, state_matrix=a)
    occ, failed = [], []
    for name in names:
        try:
            occ.append(modes.occupations(rotating_covariance(
                occupation_design(model, modes, omega_rad_s, sample_rate_hz, name))))
        except (SaddlectlError, ArithmeticError, np.linalg.LinAlgError) as exc:
            occ.append(np.full(3, math.nan))
            failed.append(f"{name}: {failure_line(exc)}")
    return PointOccupations(
        occupation=np.array(occ), floor=floor.occupations,
        weak_floor=floor.weak_measurement_occupations,
        weak_parameter=floor.weak_measurement_parameter,
        gas_heating=mode_heating_rates(modes, thermal),
        status=(PointStatus.FAILED.describe("designs " + "; ".join(failed)) if failed
                else PointStatus.OK.describe()))


def lowest_occupations(occupation, names) -> tuple[np.ndarray, np.ndarray]:
    """The lowest occupation of each mode over the designs, and the design that reaches it.

    Parameters
    ----------
    occupation : ndarray (..., n_designs, 3)
        Predicted occupations (NaN for a design that failed).
    names : sequence of str
        The designs' names (``n_designs``).

    Returns
    -------
    lowest : ndarray (..., 3)
        NaN where every design failed.
    design : ndarray of str (..., 3)
        The name of the best design per mode ("" where every design failed).
    """
    occ = np.asarray(occupation, float)
    with np.errstate(invalid="ignore"):
        finite = np.isfinite(occ)
        best_idx = np.argmin(np.where(finite, occ, np.inf), axis=-2)
        best = np.where(finite.any(axis=-2), np.take_along_axis(
            occ, best_idx[..., None, :], axis=-2)[..., 0, :], np.nan)
    best_name = np.where(finite.any(axis=-2), np.array(names, dtype=object)[best_idx], "")
    return best, best_name.astype(str)


def lowest_total_design(occupation, names) -> str:
    """The design of lowest total occupation over the three modes ("" if none has all three).

    Parameters
    ----------
    occupation : ndarray (n_designs, 3)
    names : sequence of str
    """
    occ = np.asarray(occupation, float)
    total = np.where(np.all(np.isfinite(occ), axis=1), np.nansum(occ, axis=1), np.inf)
    return names[int(np.argmin(total))] if np.isfinite(total).any() else ""


def failure_line(exc: BaseException) -> str:
    """``Type: first line`` of an exception (at most 300 characters), for a status."""
    return f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"[:300]
