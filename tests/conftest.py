import os

# One test process per core (pytest-xdist, -n auto): an OpenBLAS thread pool in each would put
# twice as many threads as cores on the machine, and its idle threads spin between the small
# matrix products the package is made of (a calibration fit took 3x longer). Set before numpy loads.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import math
import shutil

import pytest
from testkit import MODELS, STUDIES


@pytest.fixture(scope="session")
def table1():
    from saddlectl import load_model

    return load_model(MODELS / "paper_table1.yaml")


@pytest.fixture(scope="session")
def table1_no_scattering():
    from saddlectl import load_model

    return load_model(MODELS / "paper_table1.yaml", {"forces.scattering": False})


# the fuzzed contract (tests/test_fuzz_*.py): a fixed, derandomised budget by default (CI); a longer
# random search with ``pytest --hypothesis-profile=long tests/test_fuzz_*.py``
from hypothesis import HealthCheck, settings  # noqa: E402

settings.register_profile(
    "ci", derandomize=True, max_examples=30, deadline=None, database=None, print_blob=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                           HealthCheck.filter_too_much, HealthCheck.data_too_large])
settings.register_profile("long", settings.get_profile("ci"), derandomize=False, max_examples=600)


def pytest_configure(config):
    """The ``ci`` profile unless ``--hypothesis-profile`` names another."""
    if not config.getoption("hypothesis_profile", None):
        settings.load_profile("ci")


# --- the feedback setup's designs, shared by the gain export, design check and kept-results tests ---
@pytest.fixture(scope="session")
def model():
    from saddlectl import load_model

    return load_model(MODELS / "paper_feedback.yaml")


@pytest.fixture(scope="session")
def lqg(model):
    from saddlectl.control.lqg import design_lti_lqg

    return design_lti_lqg(model, 1.5 * model.omega_c_closed_form())


@pytest.fixture(scope="session")
def lti(model, lqg):
    from saddlectl.control.design import as_gain_design

    return as_gain_design(lqg, equilibrium_m=(0.0, 0.0, model.z_eq_m), theta0_rad=0.25)


@pytest.fixture(scope="session")
def sampled(model, lqg):
    from saddlectl.control.sampled import design_periodic_lqg

    omega = lqg.omega_rad_s
    return {delay: design_periodic_lqg(model, omega, 8 * omega / math.pi, delay_samples=delay)
            for delay in (0, 1)}


@pytest.fixture(scope="session")
def fig9_run(tmp_path_factory):
    """results.nc of the Fig. 9 study's smoke run."""
    from saddlectl.cli import main

    out = tmp_path_factory.mktemp("fig9")
    code = main(["run", str(STUDIES / "paper_fig9_lqg_cooling.yaml"), "--smoke", "--out", str(out),
                 "--no-progress"])
    assert code == 0
    return out / "paper_fig9_lqg_cooling" / "results.nc"


@pytest.fixture
def results(tmp_path, fig9_run):
    """A results folder holding only a copy of the fig9 smoke run's results.nc."""
    folder = tmp_path / "paper_fig9_lqg_cooling"
    folder.mkdir()
    shutil.copy(fig9_run, folder / "results.nc")
    return folder
