"""lens_vs_paraxial: the window keys of issue 28, exactly as the issue names them."""

import json
from pathlib import Path

import pytest

from saddlectl.cli import main

STUDIES = Path(__file__).resolve().parents[2] / "studies"


@pytest.mark.slow
def test_window_keys_and_both_force_models(tmp_path):
    """One filling factor inside the NA 0.6 window and one below it, circular polarisation, no
    Floquet, no Monte Carlo: both force models and the window at the setup's NA."""
    assert main(["run", str(STUDIES / "lens_vs_paraxial.yaml"), "--no-progress", "--out", str(tmp_path),
                 "--set", "params.filling_factors=[0.55,0.7]", "--set", "params.apertures=[true]",
                 "--set", "params.polarizations=[circular]", "--set", "params.floquet=false",
                 "--set", "params.monte_carlo=null",
                 "--set", "params.window_numerical_apertures=[0.6]"]) == 0
    s = json.loads((tmp_path / "lens_vs_paraxial" / "summary.json").read_text())
    f_min, f_max = s["axial_equilibrium_filling_factor_min"], s["saddle_filling_factor_max"]
    assert 0.55 < f_min < 0.7 < f_max < 0.8
    assert s["window"]["0.6"] == {"saddle_filling_factor_max": f_max,
                                  "axial_equilibrium_filling_factor_min": f_min}
    gradient = s["cases"]["aperture/circular"]["by_filling_factor"]
    scattering = s["cases"]["aperture/circular/with_scattering"]["by_filling_factor"]
    assert gradient["0.7"]["z_eq_m"] == 0.0 and gradient["0.55"]["status"] == "ok"
    assert scattering["0.7"]["z_eq_m"] > 1e-6 and scattering["0.7"]["status"] == "ok"
    assert scattering["0.55"]["z_eq_m"] is None  # NaN in the dataset
    assert scattering["0.55"]["status"].startswith("failed: no axial equilibrium")
