"""The bit-true integer LQG (saddlectl.control.fixed_point_controller)."""

from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from saddlectl import load_model
from saddlectl.control.delay import delay_design
from saddlectl.control.fixed_point_controller import (
    check_fixed_point,
    fixed_point_lqg,
    round_shift,
)
from saddlectl.control.sampled import design_periodic_lqg
from saddlectl.errors import ConfigError, ConfigWarning
from saddlectl.linear.sampled import commensurate_sample_rates
from saddlectl.verification.designs import simulate_designs

MODELS = Path(__file__).resolve().parents[2] / "models"


@pytest.fixture(scope="module")
def problem():
    model = load_model(MODELS / "paper_feedback.yaml")
    omega = 1.5 * model.omega_c_closed_form()
    fs = commensurate_sample_rates(omega, 20e6)[0]
    r = 100 * np.eye(3) / (model.mass_kg * omega**2)
    base = design_periodic_lqg(model, omega, fs, R=r)
    return model, {d: delay_design(base, delay_samples=d) for d in (0, 2)}


def test_round_shift_ties():
    acc = np.array([3, 5, -5, 7, -7, 6, -6, 2], np.int64)  # / 2: 1.5 2.5 -2.5 3.5 -3.5 3 -3 1
    assert round_shift(acc, 1, "half-away").tolist() == [2, 3, -3, 4, -4, 3, -3, 1]
    assert round_shift(acc, 1, "convergent").tolist() == [2, 2, -2, 4, -4, 3, -3, 1]
    assert round_shift(np.array([7, -7, 5]), 2, "half-away").tolist() == [2, -2, 1]  # 1.75, 1.25


def _exact_step(tables, phase, state, adc):
    """Python-integer reference: exact sums, Fraction rounding, saturation."""
    w = [int(v) for v in state] + [int(v) for v in adc]

    def out(q, shift, bits):
        res = []
        for row in q[phase]:
            acc = sum(int(c) * x for c, x in zip(row, w, strict=True))
            frac = Fraction(abs(acc), 2**shift)
            r = int(frac) + (1 if frac - int(frac) >= Fraction(1, 2) else 0)
            r = -r if acc < 0 else r
            hi = 2 ** (bits - 1) - 1
            res.append(max(-hi, min(hi, r)))
        return res

    v = out(tables.q_v, tables.shift_v, tables.dac_bits)
    s = out(tables.q_s, tables.shift_s, tables.state_bits)
    if tables.design.delay_samples:
        s[-3:] = v
    return v, s


@pytest.mark.parametrize("d", [0, 2])
def test_integer_step_equals_exact_integer_arithmetic(problem, d):
    _, designs = problem
    tables = fixed_point_lqg(designs[d])
    rng = np.random.default_rng(5)
    state = rng.integers(-2**20, 2**20, size=(64, tables.lsb_s.size))
    adc = rng.integers(-2**14, 2**14, size=(64, 3))
    for row in range(64):
        phase = int(rng.integers(tables.n_phases))
        v, s, _ = tables.step_counts(phase, state[row:row + 1], adc[row:row + 1])
        v_ref, s_ref = _exact_step(tables, phase, state[row], adc[row])
        assert v[0].tolist() == v_ref and s[0].tolist() == s_ref


def test_check_against_float_and_refusal(problem):
    model, designs = problem
    good = check_fixed_point(fixed_point_lqg(designs[2], int_bits=3, frac_bits=28), model)
    assert good.relative_difference < good.tolerance
    with pytest.raises(ConfigError, match=r"Q1\.8 coefficients with 24-bit states.* too short"):
        check_fixed_point(fixed_point_lqg(designs[2], int_bits=1, frac_bits=8), model)


def test_bad_words_and_scaling(problem):
    _, designs = problem
    with pytest.raises(ConfigError, match="accumulator_bits: got 64, expected at least"):
        fixed_point_lqg(designs[0], state_bits=40)
    with pytest.raises(ConfigError, match="rounding: got 'up'"):
        fixed_point_lqg(designs[0], rounding="up")
    with pytest.warns(ConfigWarning, match="ADC signal spans only"):
        fixed_point_lqg(designs[0], adc_lsb_m=1e-9)


def test_integer_loop_on_the_plant_follows_the_float_loop(problem):
    """Common random numbers on the linear plant: the integer loop's energies differ from the
    float loop's by the rounding alone, predicted at < 1e-3 relative; 1 % allowed."""
    model, designs = problem
    des = designs[2]
    fs = des.plant.sample_rate_hz
    runs = simulate_designs(model, {"float": des, "fixed": fixed_point_lqg(des)}, n_particles=8,
                            duration_s=30e-6, dt_s=1 / (2 * fs), seed=4, plant="linear",
                            warmup_s=5e-6)
    ratio = runs["fixed"].simulated_energy_J / runs["float"].simulated_energy_J
    assert np.all(np.abs(ratio - 1) < 0.01)
