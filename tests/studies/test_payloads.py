"""A task's model rebuilt from its setup's JSON (saddlectl.studies.payloads)."""

from pathlib import Path

from saddlectl import load_model
from saddlectl.studies.payloads import model_of, setup_json

MODELS = Path(__file__).resolve().parents[2] / "models"


def test_model_from_json_is_the_same_model_and_cached():
    model = load_model(MODELS / "paper_table1.yaml")
    text = setup_json(model)
    rebuilt = model_of(text)
    assert rebuilt.setup == model.setup
    assert rebuilt.omega_c_closed_form() == model.omega_c_closed_form()  # bit for bit
    assert (rebuilt.equilibrium_state == model.equilibrium_state).all()
    assert model_of(text) is rebuilt
