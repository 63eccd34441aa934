"""Quantum figures of merit: normal modes of the rotating-frame Hamiltonian, occupations, Gaussian
states, heating and force sensitivity.

The names below are what a user calls; everything else stays importable
from its module (:mod:`~saddlectl.quantum.normal_modes`, :mod:`~saddlectl.quantum.gaussian_states`,
:mod:`~saddlectl.quantum.heating`, :mod:`~saddlectl.quantum.force_sensitivity`).
"""

from saddlectl.quantum.force_sensitivity import (
    ForceSensitivity,
    force_sensitivity,
    minimum_force_noise,
    standard_quantum_limit_N2_per_hz,
)
from saddlectl.quantum.gaussian_states import (
    GaussianFigures,
    GaussianState,
    figures_of_merit,
    ground_state,
    sample_wigner,
    thermal_state,
)
from saddlectl.quantum.heating import (
    ConditionalOccupations,
    conditional_occupations,
    mode_heating_rates,
    occupation_weight,
    recoil_comparison,
)
from saddlectl.quantum.normal_modes import MODE_NAMES, NormalModes, normal_modes, normal_modes_of

__all__ = [
    "MODE_NAMES",
    "ConditionalOccupations",
    "ForceSensitivity",
    "GaussianFigures",
    "GaussianState",
    "NormalModes",
    "conditional_occupations",
    "figures_of_merit",
    "force_sensitivity",
    "ground_state",
    "minimum_force_noise",
    "mode_heating_rates",
    "normal_modes",
    "normal_modes_of",
    "occupation_weight",
    "recoil_comparison",
    "sample_wigner",
    "standard_quantum_limit_N2_per_hz",
    "thermal_state",
]
