"""saddlectl: design and check the control of a nanoparticle in an all-optical rotating saddle trap."""

from saddlectl.errors import ConfigError, SaddlectlError, SolverError
from saddlectl.model import TrapModel, load_model

__all__ = ["ConfigError", "SaddlectlError", "SolverError", "TrapModel", "load_model"]
