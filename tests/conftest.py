from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
STUDIES = ROOT / "studies"


@pytest.fixture(scope="session")
def table1():
    from saddlectl import load_model

    return load_model(MODELS / "paper_table1.yaml")


@pytest.fixture(scope="session")
def table1_no_scattering():
    from saddlectl import load_model

    return load_model(MODELS / "paper_table1.yaml", {"forces.scattering": False})
