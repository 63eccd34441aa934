"""Bad arguments of the Python API (issue 26, part 7): each raises ConfigError naming the argument.

Each case is called in the form the issue gives; the message is one short line.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from testkit import MODELS

import saddlectl
from saddlectl import load_model
from saddlectl.checks import count, finite_array, finite_number, positive_number
from saddlectl.control.lqg import design_lti_lqg
from saddlectl.errors import ConfigError
from saddlectl.protocols.protocol import Protocol
from saddlectl.quantum.normal_modes import normal_modes
from saddlectl.simulator.feedback import ColdDamping


@pytest.fixture(scope="module")
def feedback():
    return load_model(MODELS / "paper_feedback.yaml")


def refused(match, func, *args, **kwargs) -> str:
    """The one-line message of the ConfigError ``func(*args, **kwargs)`` raises."""
    with pytest.raises(ConfigError, match=match) as info:
        func(*args, **kwargs)
    message = str(info.value)
    assert "\n" not in message and len(message) < 300, message
    assert "np.float" not in message and "array(" not in message, message
    return message


@pytest.mark.parametrize("tolerance", [0, -1, math.nan, 1.0, "1e-6"])
def test_omega_c_numerical_refuses_a_tolerance_outside_0_1(table1, tolerance):
    refused("^tolerance: got", table1.omega_c_numerical, tolerance=tolerance)


def test_omega_c_numerical_stops_at_machine_precision(table1):
    default = table1.omega_c_numerical()
    finest = table1.omega_c_numerical(tolerance=1e-300)  # used to loop forever
    # both brackets hold the boundary; the default one is 1e-12 of the (larger) upper end wide
    assert finest == pytest.approx(default, rel=1e-10)


@pytest.mark.parametrize("omega", [math.nan, math.inf, "fast", True, None, [1.0, 2.0]])
def test_rotating_frame_matrices_need_a_finite_rate(table1, omega):
    message = refused("^omega_rad_s: got", table1.rotating_frame_matrices, omega)
    assert "Function" not in message  # no CasADi prototype dump


def test_rotating_frame_matrices_need_a_finite_angle(table1):
    refused("^theta_rad: got nan", table1.rotating_frame_matrices, 1e6, math.nan)


def test_normal_modes_need_a_finite_rate(table1):
    refused("^omega_rad_s: got nan", normal_modes, table1, math.nan)
    refused("^omega_rad_s: got inf", normal_modes, table1, math.inf)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"input_weight": -1}, "^input_weight: got -1, expected a finite number > 0"),
    ({"input_weight": 0}, "^input_weight: got 0"),
    ({"input_weight": math.nan}, "^input_weight: got nan"),
    ({"filter_noise_factor": -1}, "^filter_noise_factor: got -1"),
    ({"R": -np.eye(3)}, "^R: expected a positive definite weight, got smallest eigenvalue -1"),
    ({"R": np.eye(2)}, r"^R: expected shape \(3, 3\), got \(2, 2\)"),
    ({"Q": np.full((6, 6), math.nan)}, r"^Q\[0, 0\]: got nan, expected finite values"),
    ({"Q": np.diag([1.0, 1, 1, 1, 1, -1])}, "^Q: expected a positive semidefinite weight"),
    ({"Q": np.triu(np.ones((6, 6)))}, "^Q: expected a symmetric matrix"),
])
def test_design_lti_lqg_refuses_bad_weights(feedback, kwargs, match):
    refused(match, design_lti_lqg, feedback, 1.5 * feedback.omega_c_closed_form(), **kwargs)


@pytest.mark.parametrize("omega", [math.nan, -1.0, 0.0])
def test_design_lti_lqg_needs_a_positive_rate(feedback, omega):
    refused("^omega_rad_s: got", design_lti_lqg, feedback, omega)


def test_protocol_refuses_omega_above_its_own_omega_max():
    message = refused("omega_max_rad_s", Protocol, [0.0, 1e-6, 2e-6], [1e6, 3e6, 0.0],
                      omega_max_rad_s=2e6, slew_limit_rad_s2=1e13)
    assert "got 3e+06 rad/s at t = 1e-06 s" in message
    refused("outside", Protocol, [0.0, 1e-6], [1e6, -1e3], omega_max_rad_s=2e6, slew_limit_rad_s2=1e13)
    refused("omega_max_rad_s: got nan", Protocol, [0.0, 1e-6], [1e6, 0.0], omega_max_rad_s=math.nan,
            slew_limit_rad_s2=1e13)
    refused("slew_limit_rad_s2: got -1", Protocol, [0.0, 1e-6], [1e6, 0.0], omega_max_rad_s=2e6,
            slew_limit_rad_s2=-1)
    refused(r"omega_rad_s\[1\]: got nan", Protocol, [0.0, 1e-6], [1e6, math.nan], omega_max_rad_s=2e6,
            slew_limit_rad_s2=1e13)
    # at the bound within the checks' relative tolerance is admissible
    assert Protocol([0.0, 1e-6], [2e6 * (1 + 1e-12), 0.0], omega_max_rad_s=2e6,
                    slew_limit_rad_s2=1e13).violations() == []


def test_cold_damping_checks_its_arguments():
    refused("^mass_kg: got -1 kg", ColdDamping, mass_kg=-1, gains_per_s=[math.nan] * 3,
            sample_rate_hz=-1)
    refused(r"^gains_per_s\[0\]: got nan", ColdDamping, mass_kg=1e-17, gains_per_s=[math.nan] * 3,
            sample_rate_hz=-1)
    refused("^sample_rate_hz: got -1 Hz", ColdDamping, mass_kg=1e-17, gains_per_s=[1.0] * 3,
            sample_rate_hz=-1)
    refused(r"^gains_per_s: expected shape \(3,\)", ColdDamping, 1e-17, [1.0, 1.0], 1e6)
    refused("^gains_per_s: got .* expected damping rates >= 0", ColdDamping, 1e-17, [1.0, -1.0, 1.0], 1e6)
    ok = ColdDamping(np.float32(1e-17), np.array([1.0, 2.0, 3.0]), np.int64(10**6))
    assert ok.sample_rate_hz == 1e6 and ok.gains.tolist() == [1.0, 2.0, 3.0]


class _Zero:
    def reset(self):
        pass

    def step(self, t, y):
        return np.zeros_like(y)


@pytest.mark.parametrize(("override", "match"), [
    ({"initial": np.full((2, 6), math.nan)}, r"^initial\[0, 0\]: got nan, expected finite values"),
    ({"initial": np.zeros((2, 5))}, r"^initial: expected shape \(2, 6\), got \(2, 5\)"),
    ({"escape_radius_m": -1}, "^escape_radius_m: got -1 m, expected a finite number > 0 m"),
    ({"escape_radius_m": math.nan}, "^escape_radius_m: got nan"),
    ({"force_limit_N": -1, "controller": _Zero(), "sample_rate_hz": 5e7},
     "^force_limit_N: got -1 N, expected bounds > 0 N"),
    ({"force_limit_N": [1e-15, math.nan, 1e-15]}, r"^force_limit_N\[1\]: got nan"),
    ({"force_limit_N": [1e-15, 1e-15]}, r"^force_limit_N: got shape \(2,\)"),
    ({"delay_samples": -1}, "^delay_samples: got -1, expected an integer >= 0"),
    ({"delay_samples": 1.5}, "^delay_samples: got 1.5, expected an integer >= 0"),
    ({"omega": True}, "^omega: got True, expected a rate in rad/s"),
    ({"sample_rate_hz": 1e9, "controller": _Zero()},
     r"^sample_rate_hz: got 1e\+09 Hz with dt_s = 2e-09 s, above the step rate 1/dt_s = 5e\+08 Hz"),
    ({"sample_rate_hz": 3e8, "controller": _Zero()},
     r"^sample_rate_hz: got 3e\+08 Hz .* a sample period of 1.66667 steps; .* dt_s = 1.66667e-09 s"),
    ({"sample_rate_hz": 2e8, "controller": _Zero()},
     "^sample_rate_hz: got 2e.08 Hz .* a sample period of 2.5 steps; expected a whole number"),
    ({"sample_rate_hz": -1.0}, "^sample_rate_hz: got -1 Hz, expected a finite number > 0 Hz"),
])
def test_simulate_refuses_bad_arguments(table1, override, match):
    args = {"omega": 1.5 * table1.omega_c_closed_form(), "duration_s": 1e-7, "dt_s": 2e-9,
            "n_particles": 2, "seed": 0, **override}
    refused(match, saddlectl.simulate, table1, **args)


def test_simulate_takes_numpy_arguments_and_whole_step_sample_periods(table1):
    ds = saddlectl.simulate(table1, omega=np.float32(1.5 * table1.omega_c_closed_form()),
                            duration_s=2e-8, dt_s=2e-9, n_particles=np.int64(2), seed=np.int64(0),
                            controller=_Zero(), sample_rate_hz=1 / 6e-9, delay_samples=np.int64(1),
                            force_limit_N=np.float64(1e-15), escape_radius_m=np.float32(1e-5))
    assert ds.sizes["particle"] == 2 and bool(ds["survived"].all())


def test_the_checks_refuse_bools_and_take_numpy_numbers():
    assert finite_number("x", np.float32(0.5)) == 0.5 and type(finite_number("x", np.int64(3))) is float
    assert count("n", np.int64(4), minimum=1) == 4
    assert positive_number("r", 0, allow_zero=True) == 0.0
    for check, value in [(finite_number, True), (count, True), (positive_number, np.bool_(True))]:
        with pytest.raises(ConfigError, match=r"^x: got True"):
            check("x", value, **({"minimum": 0} if check is count else {}))
    refused("^a: got a str, expected an array of real numbers", finite_array, "a", "abc")


@pytest.mark.parametrize(("options", "match"), [
    ({"duration_s": 1e300}, r"duration_s: .* steps; expected at most 1e\+12 steps"),  # used to be round(inf)
    ({"save_every": 2**63}, r"save_every: got .*expected an integer >= 1 and <= 1e\+12"),  # numba overflow
    ({"n_particles": 10**30}, r"n_particles: got .*expected an integer >= 1 and <= 1e\+09"),
    ({"escape_radius_m": 1e200}, r"escape_radius_m: got 1e\+200 m, expected at most 1 m"),  # r^2 overflowed
    ({"sample_rate_hz": 5e-324}, r"sample_rate_hz: .* steps; expected between 1 and 1e\+12 steps"),
])
def test_simulate_refuses_what_overflows(table1, options, match):
    """Found by the fuzz of issue 26: numbers in range for their own check that overflow together."""
    args = {"omega": 1.5 * table1.omega_c_closed_form(), "duration_s": 2e-7, "dt_s": 1e-8,
            "n_particles": 2, "seed": 0, **options}
    with pytest.raises(ConfigError, match=match):
        saddlectl.simulate(table1, **args)
