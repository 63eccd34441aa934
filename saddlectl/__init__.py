"""saddlectl: design and check the control of a nanoparticle in an all-optical rotating saddle trap."""

from saddlectl.errors import ConfigError, SaddlectlError, SolverError
from saddlectl.model import TrapModel, load_model

__all__ = ["ConfigError", "SaddlectlError", "SolverError", "TrapModel", "load_model", "simulate"]


def __getattr__(name):
    # ``saddlectl.simulate`` (callable) is imported on first use: it loads numba
    if name == "simulate":
        import importlib

        return importlib.import_module("saddlectl.simulate")
    raise AttributeError(f"module 'saddlectl' has no attribute {name!r}")
