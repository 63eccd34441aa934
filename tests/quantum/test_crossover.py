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
