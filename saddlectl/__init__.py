"""saddlectl: design and check the control of a nanoparticle in an all-optical rotating saddle trap.

Public entry points: :func:`load_model`, :func:`simulate`, :func:`open_results` (a results folder
in Python: its dataset, summary and figures), :func:`init_project` and ``__version__``; the
subpackages (``saddlectl.control``, ``saddlectl.stability``, ``saddlectl.protocols``,
``saddlectl.io``, ...) export their own public names. ``TrapModel``, ``load_model`` and ``Results``
are resolved on first use, so that importing the package (and starting the command
line) stays cheap.

The library reports what it does through :mod:`logging` (loggers ``saddlectl.*``, silent unless
configured: ``logging.basicConfig(level=logging.INFO)`` shows them); the command line sets the level
with ``-q`` / ``-v``.
"""

import logging
from typing import TYPE_CHECKING

from saddlectl.errors import ConfigError, SaddlectlError, SolverError
from saddlectl.io.run_record import package_version

if TYPE_CHECKING:
    from saddlectl.model import TrapModel, load_model
    from saddlectl.studies.results import Results

logging.getLogger(__name__).addHandler(logging.NullHandler())

#: version of the installed package (from its metadata)
__version__ = package_version()

__all__ = ["ConfigError", "Results", "SaddlectlError", "SolverError", "TrapModel", "__version__",
           "init_project", "load_model", "open_results", "simulate"]


def simulate(model, *, omega, duration_s: float, dt_s: float, n_particles: int, seed: int, **options):
    """Simulate an ensemble of particles on the nonlinear plant (lab frame).

    A plain function that imports the simulator (and numba) on first use; see
    :func:`saddlectl.simulator.core.simulate` for the keyword-only options and the returned
    :class:`xarray.Dataset`.
    """
    from saddlectl.simulator.core import simulate as _simulate_impl

    return _simulate_impl(model, omega=omega, duration_s=duration_s, dt_s=dt_s,
                          n_particles=n_particles, seed=seed, **options)


def open_results(folder):
    """Open a results folder of ``saddlectl run``: its dataset, its summary and its figures.

    ``ds, summary = saddlectl.open_results(folder)`` unpacks it; the returned
    :class:`~saddlectl.studies.results.Results` also has ``.folder``, ``.kind`` and ``.figures()``
    (the study's matplotlib figures, rebuilt from the dataset). A plain function that imports the
    study layer on first use; see :func:`saddlectl.studies.results.open_results`.

    Parameters
    ----------
    folder : str or Path
        ``DIR/<study name>/`` (holds ``results.nc`` and ``summary.json``).

    Returns
    -------
    saddlectl.studies.results.Results

    Raises
    ------
    ConfigError
        One line naming the path when it is not such a folder.
    """
    from saddlectl.studies.results import open_results as _open_results_impl

    return _open_results_impl(folder)


def init_project(path):
    """Write a project folder with the shipped setups and studies (``saddlectl init DIR``).

    A plain function that imports the study layer on first use; see
    :func:`saddlectl.studies.project.init_project` for what it writes and the returned
    :class:`~saddlectl.studies.project.ProjectFiles`.
    """
    from saddlectl.studies.project import init_project as _init_project_impl

    return _init_project_impl(path)


if not TYPE_CHECKING:
    from saddlectl.lazy import lazy_exports

    __getattr__, __dir__ = lazy_exports(__name__, globals())
