"""The design model: units through pint and their formatting, matrix signals, compensator, layering."""

import subprocess
import sys

import numpy as np
import pytest

from saddlectl.config.units import unit_registry
from saddlectl.control.design import CompensatorMatrices, GainDesign, as_gain_design, format_unit
from saddlectl.errors import ConfigError


@pytest.mark.parametrize(("text", "expected"), [
    ("N*s/m", "N*s/m"),
    ("s*N/m", "N*s/m"),  # fixed symbol order J, W, N, kg, m, s, ...
    ("1/s**2", "1/s^2"),
    ("m^2 s", "m^2*s"),
    ("m/N/s^2", "m/(N*s^2)"),
    ("J * s / m^2", "J*s/m^2"),
    ("m/m", "1"),
    ("1", "1"),
    ("", "1"),
    ("kg*m/s", "kg*m/s"),
    ("mm/(N*s)", "mm/(N*s)"),
    ("Hz*V/A", "Hz*V/A"),
])
def test_format_unit(text, expected):
    assert format_unit(text) == expected


def test_format_unit_of_pint_products():
    ureg = unit_registry()
    m, s, n = (ureg.parse_units(u) for u in ("m", "s", "N"))
    assert format_unit(m / n / s) == "m/(N*s)"
    assert format_unit((m / s) / m / s) == "1/s^2"
    assert format_unit(n * (m / s) ** -1) == "N*s/m"
    # pint's own compact format is not the file format
    assert f"{m ** 2 * s:~C}" == "m**2*s" and f"{m / n / s ** 2:~C}" == "m/N/s**2"


def test_entry_units_follow_the_signal_units():
    t = np.arange(2) * 1e-6
    g = as_gain_design({"K": np.ones((2, 1, 2)), "L": np.ones((2, 2, 1)), "t_grid": t, "omega_rad_s": 1.0,
                        "state_units": ("m", "rad"), "input_units": ("V",), "output_units": ("m",),
                        "state_labels": ("x", "phi"), "input_labels": ("u",), "output_labels": ("y",)})
    np.testing.assert_array_equal(g.entry_units("K"), np.array([["V/m", "V/rad"]], dtype=object))
    np.testing.assert_array_equal(g.entry_units("L"), np.array([["1/s"], ["rad/(m*s)"]], dtype=object))
    assert g.units_of("K") == "V/m (columns x); V/rad (columns phi)"
    assert g.matrix_info("L") == ("state", "output", g.matrix_info("L").description)


def test_bad_unit_is_a_config_error():
    with pytest.raises(ConfigError, match=r"design.state_units: cannot parse the unit 'furlongs\^' "):
        as_gain_design({"K": np.ones((1, 1)), "L": np.ones((1, 1)), "A": np.ones((1, 1)),
                        "B": np.ones((1, 1)), "C": np.ones((1, 1)), "omega_rad_s": 1.0,
                        "state_units": ("furlongs^",)})
    with pytest.raises(ConfigError, match="unknown matrix 'Z'"):
        GainDesign.matrix_info("Z")


def test_compensator_matrices():
    a, b, c = -np.eye(2), np.eye(2), np.eye(2)
    k, ell = 0.5 * np.eye(2), 0.25 * np.eye(2)
    g = as_gain_design({"K": k, "L": ell, "A": a, "B": b, "C": c, "omega_rad_s": 1.0})
    comp = g.compensator()
    assert isinstance(comp, CompensatorMatrices) and comp.dt_s == 0.0
    np.testing.assert_array_equal(comp.A, a - b @ k - ell @ c)
    assert set(comp.arrays()) == set(CompensatorMatrices.SIGNALS) == set("ABCD")


def test_io_does_not_import_control():
    code = ("import sys, saddlectl.io.gain_export, saddlectl.io.fixed_point, "
            "saddlectl.io.design_dataset\n"
            "print(sorted(m for m in sys.modules if m.startswith('saddlectl.control')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_sampled_designs_are_read_by_their_type():
    """A SampledLqgDesign gives its gains, plant and weights; a DelayedLqgDesign of 2 samples is
    refused; an object that only looks like one (plant, delay_samples) is read by its attributes."""
    import math
    from pathlib import Path
    from types import SimpleNamespace

    from saddlectl import load_model
    from saddlectl.control.delay import delay_design
    from saddlectl.control.sampled import design_periodic_lqg

    model = load_model(Path(__file__).resolve().parents[2] / "models" / "paper_feedback.yaml")
    omega = 1.5 * model.omega_c_closed_form()
    design = design_periodic_lqg(model, omega, 12 * omega / math.pi)
    g = as_gain_design(design)
    assert (g.kind, g.estimator_form) == ("discrete-periodic", "current")
    np.testing.assert_array_equal(g.L, design.M)  # delay 0: the measurement-update gains
    np.testing.assert_array_equal(g.A_d, design.plant.A_d)
    with pytest.raises(ConfigError, match=r"design\.delay_samples: got 2, expected 0 \(current\)"):
        as_gain_design(delay_design(design, delay_samples=2))
    mimic = SimpleNamespace(plant=design.plant, delay_samples=0, K=np.ones((1, 2)),
                            L=np.ones((2, 1)), A=-np.eye(2), B=np.ones((2, 1)), C=np.ones((1, 2)),
                            omega_rad_s=omega)
    assert as_gain_design(mimic).kind == "continuous-lti"


@pytest.mark.parametrize("delay", [0, 1])
def test_a_delayed_design_of_zero_or_one_sample_is_stored_as_its_base_design(sampled, delay):
    """A DelayedLqgDesign of 0 or 1 sample of latency (it raised AttributeError) gives the gains of
    the SampledLqgDesign designed for that latency, in the filter (0) or predictor (1) form; its own
    state-space controller has the feedthrough those gains give: D_c[k] = -K_k M_k (0) or
    -K_{k+1} L_k (1, the command of y_k acts one sample later)."""
    from saddlectl.control.delay import delay_design

    delayed = delay_design(sampled[0], delay_samples=delay)
    got, expected = as_gain_design(delayed), as_gain_design(sampled[delay])
    assert got.estimator_form == ("current", "predictor")[delay]
    assert got.to_dict().keys() == expected.to_dict().keys()
    for key, value in expected.to_dict().items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(got.to_dict()[key], value, err_msg=key)
        else:
            assert got.to_dict()[key] == value, key
    k = np.roll(got.K, -delay, axis=0)  # K_{k+d}
    feedthrough = -np.einsum("kij,kjl->kil", k, got.L)
    scale = np.abs(delayed.D_c).max()
    np.testing.assert_allclose(delayed.D_c, feedthrough, rtol=0, atol=1e-12 * scale)


def test_a_fixed_point_design_is_refused_by_name(sampled):
    from saddlectl.control.delay import delay_design
    from saddlectl.control.fixed_point_controller import fixed_point_lqg

    tables = fixed_point_lqg(delay_design(sampled[0], delay_samples=1))
    with pytest.raises(ConfigError, match=r"^design: got a FixedPointLqg \(integer words\), expected"):
        as_gain_design(tables)
