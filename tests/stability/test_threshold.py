"""The vectorial lens through the pipeline: TrapModel, orientation-averaged shape, Floquet threshold, info.

Reference values: the independent vectorial computation quoted in issue 15 (Debye integral, sine
condition, sqrt(cos) apodisation, x polarisation, gradient force only, 0.5 W at the focus,
Table I particle): at NA 0.6 and f0 = 0.6, orientation-averaged omega_x, omega_y, omega_z / 2 pi
= 33.7, 75.0, 10.3 kHz, Omega_c / 2 pi ~ 75 kHz, and the true (Floquet) threshold 0.6-1.0 % above
the average-shape formula.
"""

import json
import math

import numpy as np
import pytest
from testkit import MODELS

from saddlectl import load_model
from saddlectl.cli import main
from saddlectl.errors import ConfigError
from saddlectl.stability.threshold import omega_c_floquet

VECTORIAL = {"beam.focusing.model": "vectorial", "forces.scattering": False}
KHZ = 2 * math.pi * 1e3


@pytest.fixture(scope="module")
def linear_06():
    return load_model(MODELS / "paper_table1.yaml", {**VECTORIAL, "beam.focusing.filling_factor": 0.6})


def test_orientation_averaged_shape_and_threshold_at_f0_06(linear_06):
    model = linear_06
    freqs = np.sqrt(np.abs(model.focal_stiffness())) / KHZ
    np.testing.assert_allclose(freqs, [33.7, 75.0, 10.3], atol=0.06)
    assert not model.rigid and model.beam.transmission == pytest.approx(0.9532, abs=1e-4)
    closed = model.omega_c_closed_form()
    assert closed / KHZ == pytest.approx(75.0, abs=0.5)
    floquet = omega_c_floquet(model, rtol=1e-5)
    assert 1.006 < floquet / closed < 1.010


def test_circular_polarisation_rotates_rigidly():
    """Circular: the shape does not change as it turns, the Floquet threshold is the rotating-frame
    eigenvalue threshold, and (z_eq = 0 without scattering) that is the closed form."""
    model = load_model(MODELS / "paper_table1.yaml", {**VECTORIAL, "beam.focusing.filling_factor": 0.6,
                                                      "laser.polarization": "circular"})
    assert model.rigid
    assert model.omega_c_numerical() == pytest.approx(model.omega_c_closed_form(), rel=1e-8)
    assert omega_c_floquet(model, rtol=1e-7) == pytest.approx(model.omega_c_closed_form(), rel=1e-6)


def test_small_na_tends_to_the_paraxial_model():
    """NA 0.1, unclipped lens with f0 = 1: the paraxial focus of waist lambda / (pi NA); the
    vectorial corrections are O(NA^2) (5.6e-3 in the field, test_vectorial_field.py)."""
    paraxial = load_model(MODELS / "paper_table1.yaml", {"laser.numerical_aperture": 0.1,
                                                         "forces.scattering": False})
    vectorial = load_model(MODELS / "paper_table1.yaml", {
        **VECTORIAL, "laser.numerical_aperture": 0.1, "beam.focusing.aperture": False,
        "laser.polarization": "circular"})
    np.testing.assert_allclose(vectorial.focal_stiffness(), paraxial.focal_stiffness(), rtol=0.03)


def test_a_focus_without_saddle_is_reported():
    """f0 = 1 behind NA 0.6: the l = 2 parts are clipped (32 % transmitted against 86 %), both
    transverse axes trap, and there is no Omega_c."""
    model = load_model(MODELS / "paper_table1.yaml", {**VECTORIAL, "beam.focusing.filling_factor": 1.0})
    assert model.focal_stiffness()[0] < 0 and model.omega_c_closed_form() == 0.0
    with pytest.raises(ConfigError, match="no saddle"):
        omega_c_floquet(model)


def test_info_reports_the_lens(capsys):
    code = main(["info", str(MODELS / "paper_table1.yaml"), "--json", "--set",
                 "beam.focusing.model=vectorial", "--set", "beam.focusing.filling_factor=0.6",
                 "--set", "forces.scattering=false"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["focusing_model"] == "vectorial" and data["saddle"] == "yes"
    assert data["aperture_transmission"] == pytest.approx(0.9532, abs=1e-4)
    assert data["omega_y_rad_s"] / KHZ == pytest.approx(75.0, abs=0.06)
    assert data["omega_c_floquet_rad_s"] > data["omega_c_rad_s"]
    assert data["omega_c_linearised_rad_s"] is None  # NaN (JSON null): not rigid, see the Floquet threshold


def test_constant_rotating_frame_tools_refuse_a_focus_that_changes_shape(linear_06):
    """LTI designs and normal modes need a constant rotating-frame system: refused, with the way out."""
    with pytest.raises(ConfigError, match=r"laser\.polarization: a linearly polarised vectorial focus"):
        linear_06.rotating_frame_matrices(1.5 * linear_06.omega_c_closed_form())
    a, _ = linear_06.rotating_frame_matrices(1.5 * linear_06.omega_c_closed_form(), 0.3)
    assert a.shape == (6, 6)
