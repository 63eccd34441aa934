"""The fuzzed contract of the Python API's numeric arguments (issue 26).

Hypothesis draws numbers for one argument of each public function that takes numbers (the others
stay at valid values): values around a physical reference, zero, negative, tiny, huge, NaN and
infinities, as Python floats and ints, numpy scalars and 0-d arrays, and wrong types (bools,
strings, None, complex, lists). Each call either returns finite results or raises
:class:`~saddlectl.errors.ConfigError` with one short line naming the argument; a function that
documents :class:`~saddlectl.errors.SolverError` for a valid number without a solution (an Omega
where the rotating-frame motion is unstable has no normal modes, no LQG design) may raise that.
Any other exception fails the test.

Budget: the ``ci`` profile of ``tests/conftest.py`` (derandomised) runs ``max_examples`` draws per
function (``simulate``: a few particles over a few steps); ``--hypothesis-profile=long`` searches
longer.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from functools import cache

import numpy as np
import pytest
from fuzz_schema import SPECIAL_NUMBERS, WRONG_TYPES
from hypothesis import assume, given
from hypothesis import strategies as st
from testkit import MODELS

import saddlectl
from saddlectl.control import design_lti_lqg, design_periodic_lqg, design_sampled_lti_lqg
from saddlectl.control.lqg import RotatingLqgController
from saddlectl.errors import ConfigError, ConfigWarning, SolverError
from saddlectl.protocols import Protocol
from saddlectl.quantum.normal_modes import normal_modes
from saddlectl.simulator.core import MAX_STEPS
from saddlectl.simulator.feedback import ColdDamping

#: what is not a number at all
NOT_NUMBERS = (True, False, np.bool_(True), None, "1e6", 1j, *WRONG_TYPES)


def _typed(value: float) -> st.SearchStrategy:
    """``value`` as a Python float, numpy scalar, 0-d array, or (if whole) a Python or numpy int."""
    forms = [value, np.float64(value), np.array(value)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # float32 overflow to inf is a fine draw
        forms.append(np.float32(value))
    if math.isfinite(value) and value == int(value) and abs(value) < 2**62:
        forms += [int(value), np.int64(int(value))]
    return st.sampled_from(forms)


def numbers(reference: float) -> st.SearchStrategy:
    """Numbers for an argument whose valid values are about ``reference`` (and wrong types)."""
    raw = st.one_of(
        st.floats(0.2, 5.0).map(lambda f: reference * f),
        st.integers(-12, 12).map(lambda k: reference * 10.0 ** k),
        st.sampled_from(SPECIAL_NUMBERS),
        st.floats(),
        st.sampled_from([-reference, reference]),
    )
    return st.one_of(raw.flatmap(_typed), st.sampled_from(NOT_NUMBERS))


def counts(reference: int) -> st.SearchStrategy:
    """Integer arguments: small valid counts, 0, negative, huge, floats, numpy and wrong types."""
    return st.one_of(st.integers(-2, 2 * reference).flatmap(lambda n: st.sampled_from([n, np.int64(n)])),
                     st.sampled_from([2**63, 10**30, 2.0, 2.5, math.nan, np.float64(3.0), *NOT_NUMBERS]))


def assert_finite(result, depth: int = 0) -> None:
    """Every float array or number in ``result`` (a tuple, a dataclass of them) is finite."""
    if isinstance(result, np.ndarray) and result.dtype.kind in "fc":
        assert np.all(np.isfinite(result)), result
    elif isinstance(result, float):
        assert math.isfinite(result), result
    elif isinstance(result, tuple | list) and depth < 3:
        for item in result:
            assert_finite(item, depth + 1)
    elif dataclasses.is_dataclass(result) and depth < 3:
        for field in dataclasses.fields(result):
            assert_finite(getattr(result, field.name), depth + 1)


def call(func, *args, solver_error: bool = False, **kwargs):
    """``func(*args, **kwargs)``: its result, or None after a ConfigError (or a SolverError when
    ``solver_error``) of one short line; a ConfigWarning (e.g. a mass that follows a new radius)
    is allowed, in one short line too."""
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ConfigWarning)
            result = func(*args, **kwargs)
        for warning in caught:
            message = str(warning.message)
            assert warning.category is ConfigWarning, message
            assert message and "\n" not in message and len(message) < 400, message
        return result
    except (ConfigError, SolverError) as exc:
        if isinstance(exc, SolverError) and not solver_error:
            raise
        message = str(exc)
        assert message and "\n" not in message and len(message) < 400, message
        return None


@cache
def table1():
    return saddlectl.load_model(MODELS / "paper_table1.yaml")


@cache
def feedback():
    return saddlectl.load_model(MODELS / "paper_feedback.yaml")


def omega_c(model) -> float:
    return model.omega_c_closed_form()


@given(omega=numbers(1e6), theta=st.one_of(st.just(None), numbers(1.0)))
def test_rotating_frame_matrices(omega, theta):
    assert_finite(call(table1().rotating_frame_matrices, omega, theta))


@given(omega=numbers(1.5 * 5.9e5))
def test_normal_modes(omega):
    assert_finite(call(normal_modes, feedback(), omega, solver_error=True))


@given(omega=numbers(1e6), input_weight=st.one_of(st.none(), numbers(100.0)),
       filter_noise_factor=numbers(1.0))
def test_design_lti_lqg(omega, input_weight, filter_noise_factor):
    design = call(design_lti_lqg, feedback(), omega, input_weight=input_weight,
                  filter_noise_factor=filter_noise_factor, solver_error=True)
    if design is not None:
        assert_finite((design.K, design.L, design.X, design.P))


@pytest.mark.parametrize("designer", [design_periodic_lqg, design_sampled_lti_lqg])
@given(data=st.data())
def test_sampled_designers(designer, data):
    model = feedback()
    omega = 1.5 * omega_c(model)
    rate = 12 * omega / math.pi  # 12 samples per half-turn: a periodic sampled plant
    args = {"omega_rad_s": omega, "sample_rate_hz": rate, "delay_samples": 0, "theta0_rad": 0.0}
    name = data.draw(st.sampled_from(sorted(args)), label="argument")
    args[name] = data.draw(counts(2) if name == "delay_samples" else numbers(args[name]), label="value")
    design = call(designer, model, args["omega_rad_s"], args["sample_rate_hz"],
                  delay_samples=args["delay_samples"], theta0_rad=args["theta0_rad"], solver_error=True)
    if design is not None:  # a latency of 2 samples or more is a DelayedLqgDesign (state-space form)
        assert_finite((design.K, design.L) if hasattr(design, "K") else
                      (design.A_c, design.B_c, design.C_c, design.D_c))


@given(data=st.data())
def test_protocol(data):
    args = {"times_s": [0.0, 1e-6, 2e-6], "omega_rad_s": [1e6, 1.2e6, 1e6], "omega_max_rad_s": 2e6,
            "slew_limit_rad_s2": 1e12, "theta0_rad": 0.0, "feedback_windows_s": ((0.0, 1e-6),),
            "force_limit_N": 1e-15, "light_off_s": 1.5e-6}
    name = data.draw(st.sampled_from(sorted(args)), label="argument")
    reference = args[name]
    if isinstance(reference, list):
        index = data.draw(st.integers(0, len(reference) - 1), label="index")
        value = [*reference[:index], data.draw(numbers(reference[index] or 1e-6), label="value"),
                 *reference[index + 1:]]
    elif name == "feedback_windows_s":
        value = ((0.0, data.draw(numbers(1e-6), label="value")),)
    else:
        value = data.draw(numbers(reference or 1.0), label="value")
    protocol = call(Protocol, **{**args, name: value})
    if protocol is not None:
        assert_finite((protocol.omega(np.linspace(0.0, 2e-6, 5)), protocol.theta(np.linspace(0.0, 2e-6, 5))))


@given(mass=numbers(2.6e-17), gains=st.one_of(st.none(), numbers(1e4)), rate=numbers(1e7))
def test_cold_damping(mass, gains, rate):
    controller = call(ColdDamping, mass, None if gains is None else [gains] * 3, rate)
    if controller is not None:
        controller.reset()
        assert_finite(controller.step(0.0, np.zeros((2, 3))))


@cache
def lti_design():
    model = feedback()
    return design_lti_lqg(model, 1.5 * omega_c(model), input_weight=100.0)


@given(data=st.data())
def test_rotating_lqg_controller(data):
    args = {"sample_rate_hz": 5e7, "n_particles": 2, "theta0_rad": 0.0, "feedback_on_s": 0.0}
    name = data.draw(st.sampled_from(sorted(args)), label="argument")
    args[name] = data.draw(counts(2) if name == "n_particles" else numbers(args[name] or 1e-6), label="value")
    controller = call(RotatingLqgController, lti_design(), args["sample_rate_hz"], np.zeros(3),
                      args["n_particles"], theta0_rad=args["theta0_rad"], feedback_on_s=args["feedback_on_s"])
    if controller is not None:
        controller.reset()
        assert_finite(controller.step(0.0, np.zeros((args["n_particles"], 3))))


@given(data=st.data())
def test_simulate(data):
    model = table1()
    args = {"omega": 1.5 * omega_c(model), "duration_s": 2e-7, "dt_s": 1e-8, "n_particles": 2, "seed": 0,
            "save_every": 1, "escape_radius_m": 2e-6, "ellipticity": 0.0}
    name = data.draw(st.sampled_from(sorted(args)), label="argument")
    if name in ("n_particles", "seed", "save_every"):
        args[name] = data.draw(counts(3), label="value")
    else:
        args[name] = data.draw(numbers(args[name] or 0.1), label="value")
    with np.errstate(all="ignore"):
        steps = np.float64(_as_float(args["duration_s"])) / np.float64(_as_float(args["dt_s"]))
    # budget, not a gap: a valid run of more than 2e5 steps takes long; beyond MAX_STEPS it is refused
    assume(not 2e5 < steps <= MAX_STEPS)
    ds = call(saddlectl.simulate, model, **args)
    if ds is not None:
        assert_finite(ds["position"].values[:, ds["survived"].values])
        assert ds.sizes["time"] >= 1


def _as_float(value) -> float:
    """``value`` as a float for the budget filters (nan for what is not a real number)."""
    try:
        return float(value) if not isinstance(value, bool | np.bool_ | str) else math.nan
    except (TypeError, ValueError):
        return math.nan


@given(key=st.sampled_from(["particle.radius", "laser.power", "gas.pressure", "beam.modes.1.amplitude",
                            "laser.numerical_aperture", "gas.temperature", "beam.ellipticity"]),
       data=st.data())
def test_load_model_overrides(key, data):
    reference = {"particle.radius": 1.5e-7, "laser.power": 0.5, "gas.pressure": 1e3,
                 "beam.modes.1.amplitude": 0.75, "laser.numerical_aperture": 0.6, "gas.temperature": 293.0,
                 "beam.ellipticity": 0.1}[key]
    value = data.draw(numbers(reference), label="value")
    model = call(saddlectl.load_model, MODELS / "paper_table1.yaml", {key: value})
    if model is not None:
        assert_finite(model.omega_c_closed_form())


# ------------------------------------------------------------------ what the fuzz found, as examples
def test_normal_modes_refuse_a_rate_beyond_floating_point():
    with pytest.raises(ConfigError, match=r"^omega_rad_s: got 1e\+30 rad/s, too fast"):
        normal_modes(feedback(), 1e30)


@pytest.mark.parametrize(("ratio", "kwargs"), [
    (1.5, {"input_weight": 1e300}), (1.5, {"input_weight": 5e-324}), (0.15, {"filter_noise_factor": 1e12})])
def test_lti_design_without_a_riccati_solution_is_a_solver_error(ratio, kwargs):
    """Weights 300 orders of magnitude apart, an Omega far below Omega_c: scipy's errors become one.

    (The filter noise factor was 1e10 until the recoil in the focus lowered the axial backaction and
    imprecision, issue 28; at 1e10 the Riccati equation now has a solution, from 1e11 on it has none.)"""
    with pytest.raises(SolverError, match=r"^LQG design: the Riccati"):
        design_lti_lqg(feedback(), ratio * omega_c(feedback()), **kwargs)


@pytest.mark.parametrize("designer", [design_periodic_lqg, design_sampled_lti_lqg])
@pytest.mark.parametrize(("kwargs", "match"), [
    ({"omega_rad_s": "banana"}, "^omega_rad_s: got 'banana'"),
    ({"omega_rad_s": None}, "^omega_rad_s: got None"),
    ({"omega_rad_s": 5e-324}, "^sample_rate_hz: got .* samples per half-turn"),
    ({"sample_rate_hz": False}, "^sample_rate_hz: got False"),
    ({"sample_rate_hz": 1e20}, "^sample_rate_hz: got 1e\\+20 Hz, .* expected at most 10000"),
    ({"theta0_rad": None}, "^theta0_rad: got None"),
    ({"delay_samples": -1}, "^delay_samples: got -1"),
])
def test_sampled_designers_check_their_arguments(designer, kwargs, match):
    omega = 1.5 * omega_c(feedback())
    args = {"omega_rad_s": omega, "sample_rate_hz": 12 * omega / math.pi, **kwargs}
    with pytest.raises(ConfigError, match=match):
        designer(feedback(), args.pop("omega_rad_s"), args.pop("sample_rate_hz"), **args)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"sample_rate_hz": 0.0}, "^sample_rate_hz: got 0"), ({"sample_rate_hz": None}, "^sample_rate_hz"),
    ({"n_particles": 2.0}, "^n_particles: got 2"), ({"n_particles": 2**63}, "^n_particles: got"),
    ({"theta0_rad": None}, "^theta0_rad: got None"), ({"feedback_on_s": None}, "^feedback_on_s: got None"),
    ({"equilibrium_m": [0.0, math.nan, 0.0]}, "^equilibrium_m"),
])
def test_rotating_lqg_controller_checks_its_arguments(kwargs, match):
    args = {"sample_rate_hz": 5e7, "equilibrium_m": np.zeros(3), "n_particles": 2, **kwargs}
    with pytest.raises(ConfigError, match=match):
        RotatingLqgController(lti_design(), args.pop("sample_rate_hz"), args.pop("equilibrium_m"),
                              args.pop("n_particles"), **args)
