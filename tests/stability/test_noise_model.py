"""The shared technical-noise model and the one white/coloured dispatch (:mod:`saddlectl.stability`).

Setup: ``models/paper_table1.yaml`` at 1.5 Omega_c (ideal trap, 10 mbar).
"""

from pathlib import Path

import numpy as np
import pytest

from saddlectl import load_model
from saddlectl.errors import ConfigError
from saddlectl.physics.technical_noise import Spectrum
from saddlectl.stability import (
    NoiseLevels,
    coloured_response,
    setup_noise_response,
    technical_noise_response,
    white_response,
)

MODELS = Path(__file__).resolve().parents[2] / "models"


@pytest.fixture(scope="module")
def table1():
    model = load_model(MODELS / "paper_table1.yaml")
    return model, 1.5 * model.omega_c_closed_form()


def test_white_spectra_go_to_the_exact_white_response(table1):
    model, omega = table1
    spectra = {"relative_intensity": Spectrum(unit="1/Hz", level=1e-9),
               "pointing_x": Spectrum(unit="m^2/Hz", level=2e-23)}
    got = technical_noise_response(model, omega, spectra)
    expected = white_response(model, omega, NoiseLevels(relative_intensity=1e-9, pointing=(2e-23, 0.0)))
    assert got.method == expected.method and got.method.startswith("white noise")
    np.testing.assert_array_equal(got.covariance_lab, expected.covariance_lab)


def test_white_phase_noise_takes_its_bandwidth(table1):
    """``bandwidth_hz`` sets the phase variance S B that averages the saddle (white spectra only)."""
    model, omega = table1
    spectra = {"rotation_phase": Spectrum(unit="rad^2/Hz", level=1e-10)}
    got = technical_noise_response(model, omega, spectra, bandwidth_hz=1e7)
    expected = white_response(model, omega, NoiseLevels(rotation_phase=1e-10, phase_variance_rad2=1e-3))
    np.testing.assert_array_equal(got.covariance_lab, expected.covariance_lab)


def test_banded_spectra_go_to_the_coloured_response(table1):
    model, omega = table1
    spectra = {"relative_intensity": Spectrum(unit="1/Hz", level=1e-9, band_hz=(1e4, 1e6))}
    got = technical_noise_response(model, omega, spectra)
    expected = coloured_response(model, omega, spectra)
    assert got.method == expected.method and got.method.startswith("coloured noise")
    np.testing.assert_array_equal(got.occupations, expected.occupations)


def test_a_setup_without_noise_has_no_response(table1):
    model, omega = table1
    assert not model.setup.noise.relative_intensity and setup_noise_response(model, omega) is None


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"unit": "1/Hz"}, "^Spectrum: give exactly one of level or table_frequency_hz/table_psd$"),
    ({"unit": "1/Hz", "level": -1.0}, "^Spectrum: expected a finite level >= 0"),
    ({"unit": "1/Hz", "level": 1.0, "band_hz": (5.0, 1.0)}, "^Spectrum: expected band_hz"),
])
def test_bad_spectra_are_config_errors(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        Spectrum(**kwargs)
