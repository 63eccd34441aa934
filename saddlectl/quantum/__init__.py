"""Quantum figures of merit: normal modes of the rotating-frame Hamiltonian, occupations, Gaussian
states."""

from saddlectl.quantum.gaussian_states import (
    FRAMES,
    LAB_AXES,
    MODE_PAIRS,
    GaussianFigures,
    GaussianState,
    UncertaintyCheck,
    UncertaintyStatus,
    figures_of_merit,
    ground_state,
    logarithmic_negativity,
    sample_wigner,
    symplectic_eigenvalues,
    thermal_state,
)
from saddlectl.quantum.normal_modes import (
    MODE_NAMES,
    NormalModes,
    canonical_from_state,
    normal_modes,
    normal_modes_of,
    rotating_hamiltonian,
)

__all__ = [
    "FRAMES",
    "LAB_AXES",
    "MODE_NAMES",
    "MODE_PAIRS",
    "GaussianFigures",
    "GaussianState",
    "NormalModes",
    "UncertaintyCheck",
    "UncertaintyStatus",
    "canonical_from_state",
    "figures_of_merit",
    "ground_state",
    "logarithmic_negativity",
    "normal_modes",
    "normal_modes_of",
    "rotating_hamiltonian",
    "sample_wigner",
    "symplectic_eigenvalues",
    "thermal_state",
]
