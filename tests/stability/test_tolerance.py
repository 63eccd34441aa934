"""White and narrow-band noise tolerances (saddlectl.stability.tolerance)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from saddlectl.model import load_model
from saddlectl.stability import noise_response as nr
from saddlectl.stability.tolerance import band_tolerances, white_tolerances

MODELS = Path(__file__).resolve().parents[2] / "models"
TARGET = 1e3  # quanta/s


@pytest.fixture(scope="module")
def trap():
    model = load_model(MODELS / "paper_table1.yaml")
    return model, 1.5 * model.omega_c_closed_form()


def test_white_tolerance_heats_the_limiting_mode_at_the_target(trap):
    """At its heating tolerance a source heats its limiting mode at exactly the target rate (heating
    is linear in the level) and no mode faster; the MS limit is never exceeded."""
    model, omega = trap
    tol = white_tolerances(model, omega, target_quanta_per_s=TARGET)
    assert set(tol) == set(nr.SOURCES)
    for source, t in tol.items():
        assert 0 < t.tolerance <= t.ms_limit
        level = float(np.min(t.per_mode))
        rates = nr.white_response(model, omega, nr.NoiseLevels.only(source, level)
                                  ).heating_rates_quanta_per_s[source]
        assert np.max(rates) == pytest.approx(TARGET, rel=1e-6)
        if t.limited_by != "mean-square stability":
            assert t.tolerance == level


def test_band_tolerance_is_the_target_over_the_kernel(trap):
    model, omega = trap
    edges = np.geomspace(1e4, 1e6, 9)
    tol = band_tolerances(model, omega, edges, target_quanta_per_s=TARGET)
    for source, b in tol.items():
        assert b.kernel.shape == b.per_mode.shape == (8, 3) and b.ms_limit.shape == (8,)
        heated = b.kernel > 0
        factor = 2.0 if source == "pointing" else 1.0  # both transverse axes noisy
        np.testing.assert_allclose(b.per_mode[heated] * b.kernel[heated] * factor, TARGET, rtol=1e-12)
        assert np.all(np.isinf(b.per_mode[~heated]))
    assert np.all(np.isinf(tol["pointing"].ms_limit))  # additive
    rin = tol["relative_intensity"].ms_limit  # multiplicative: a finite limit near the resonances
    assert np.all(rin > 0) and np.isfinite(rin).any()
