"""The gas/recoil crossover pressure (saddlectl.quantum.crossover)."""

from pathlib import Path

import numpy as np
import pytest

from saddlectl import load_model
from saddlectl.physics.noise import thermal_force_psd
from saddlectl.quantum.crossover import gas_recoil_crossover_pressure_Pa
from saddlectl.quantum.heating import mode_heating_rates
from saddlectl.quantum.normal_modes import normal_modes

MODELS = Path(__file__).resolve().parents[2] / "models"


def test_gas_heating_equals_the_given_rates_at_the_crossover():
    """At the crossover pressure the gas heating of each mode, recomputed from the gas damping
    rate there (fluctuation-dissipation force PSD, mode_heating_rates), equals the rate given; the
    root find is to 1e-12 in log p."""
    from saddlectl.physics import gas

    model = load_model(MODELS / "paper_table1.yaml")
    modes = normal_modes(model, 1.5 * model.omega_c_closed_form())
    g, particle = model.setup.gas, model.setup.particle
    gas_at_p0 = mode_heating_rates(modes, thermal_force_psd(model.mass_kg, model.damping_rate_per_s,
                                                            model.temperature_K))
    target = gas_at_p0 * np.array([1e-3, 1e-5, 1e-7])
    crossover = gas_recoil_crossover_pressure_Pa(model, modes, target)
    assert np.all(crossover < model.setup.gas.pressure)
    for k, p in enumerate(crossover):
        gamma = gas.damping_rate(g.species, p, g.temperature, particle.radius, model.mass_kg)
        heating = mode_heating_rates(modes, thermal_force_psd(model.mass_kg, gamma,
                                                              model.temperature_K))
        assert heating[k] == pytest.approx(target[k], rel=1e-9)


def test_no_root_in_the_bracket_is_nan():
    model = load_model(MODELS / "paper_table1.yaml")
    modes = normal_modes(model, 1.5 * model.omega_c_closed_form())
    assert np.all(np.isnan(gas_recoil_crossover_pressure_Pa(model, modes, [1e300] * 3)))
    assert gas_recoil_crossover_pressure_Pa(model, modes, [1e300] * 3).shape == (3,)


def test_recoil_limits_of_the_feedback_setup():
    """Recoil heating per mode, its gas crossover and the ideal-detection floor, built from the
    pieces they are defined by; the tweezer comparison is that of the same-power tweezer."""
    from scipy import constants as sc

    from saddlectl.quantum.crossover import recoil_limits
    from saddlectl.quantum.heating import conditional_occupations

    model = load_model(MODELS / "paper_feedback.yaml")
    modes = normal_modes(model, 1.5 * model.omega_c_closed_form())
    limits = recoil_limits(model, modes)
    recoil = model.recoil_force_psd_two_sided
    np.testing.assert_allclose(limits.heating_rates_quanta_per_s, mode_heating_rates(modes, recoil),
                               rtol=1e-14)
    np.testing.assert_allclose(limits.crossover_pressure_Pa, gas_recoil_crossover_pressure_Pa(
        model, modes, limits.heating_rates_quanta_per_s), rtol=1e-14)
    # quantum-limited detection on every axis: S_imp S_rec = hbar^2 / 4
    floor = conditional_occupations(modes, force_psd_N2_s=recoil,
                                    imprecision_psd_m2_s=sc.hbar**2 / (4 * recoil))
    np.testing.assert_allclose(limits.limited_occupations, floor.occupations, rtol=1e-12)
    cmp = limits.comparison
    np.testing.assert_allclose(cmp.saddle_quanta_per_s, limits.heating_rates_quanta_per_s,
                               rtol=1e-12)
    tweezer = model.tweezer()
    axis = tweezer.recoil_force_psd_two_sided / (2 * model.mass_kg * sc.hbar
                                                 * cmp.tweezer_frequencies_rad_s)
    np.testing.assert_allclose(cmp.tweezer_axis_quanta_per_s, axis, rtol=1e-12)
    assert np.all(np.isfinite(limits.crossover_pressure_Pa))
    assert np.all(limits.limited_occupations >= 0)


def test_recoil_limits_as_dataset_variables():
    """The saddle's row of the comparison is the recoil heating of the modes (two computations of
    the same rate), the dimensions are the mode, source and lab axis."""
    import xarray as xr

    from saddlectl.quantum.crossover import RECOIL_SOURCES, recoil_limits

    model = load_model(MODELS / "paper_feedback.yaml")
    limits = recoil_limits(model, normal_modes(model, 1.5 * model.omega_c_closed_form()))
    ds = xr.Dataset(limits.variables(), coords={"source": list(RECOIL_SOURCES)})
    assert dict(ds.sizes) == {"mode": 3, "source": 3, "axis": 3}
    np.testing.assert_allclose(ds["recoil_comparison_quanta_per_s"].sel(source="saddle"),
                               ds["recoil_heating_rate_quanta_per_s"], rtol=1e-12)
    np.testing.assert_array_equal(ds["gas_recoil_crossover_pressure_Pa"], limits.crossover_pressure_Pa)
    assert ds["gas_recoil_crossover_pressure_Pa"].attrs["units"] == "Pa"
    assert ds["tweezer_frequency_rad_s"].attrs["units"] == "rad/s"
