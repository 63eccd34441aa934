"""Quantum figures of merit: normal modes of the rotating-frame Hamiltonian and occupations."""

from saddlectl.quantum.normal_modes import (
    MODE_NAMES,
    NormalModes,
    canonical_from_state,
    normal_modes,
    normal_modes_of,
    rotating_hamiltonian,
)

__all__ = ["MODE_NAMES", "NormalModes", "canonical_from_state", "normal_modes", "normal_modes_of",
           "rotating_hamiltonian"]
