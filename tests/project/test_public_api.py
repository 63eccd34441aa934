"""The curated public API: documented imports work, every ``__all__`` name resolves."""

import importlib
import inspect

import pytest

PACKAGES = ["saddlectl", "saddlectl.control", "saddlectl.stability", "saddlectl.protocols",
            "saddlectl.io", "saddlectl.linalg", "saddlectl.linear", "saddlectl.simulator",
            "saddlectl.quantum"]


def test_documented_interfaces():
    import saddlectl
    from saddlectl.control import periodic_care, periodic_dare
    from saddlectl.stability import floquet

    assert callable(floquet) and inspect.isfunction(floquet)
    assert callable(periodic_care) and callable(periodic_dare)
    assert inspect.isfunction(saddlectl.simulate) and callable(saddlectl.load_model)
    assert isinstance(saddlectl.__version__, str) and saddlectl.__version__


@pytest.mark.parametrize("name", PACKAGES)
def test_all_names_resolve(name):
    package = importlib.import_module(name)
    assert len(set(package.__all__)) == len(package.__all__)
    for public in package.__all__:
        assert getattr(package, public) is not None, f"{name}.{public}"


def test_deprecated_spellings_warn():
    import saddlectl.stability as stability
    from saddlectl.io import fixed_point

    with pytest.warns(DeprecationWarning, match="use linearization"):
        assert stability.linearisation is stability.linearization
    with pytest.warns(DeprecationWarning, match="use quantize_design"):
        assert fixed_point.quantise_design is fixed_point.quantize_design


def _public_functions():
    for name in PACKAGES[1:]:
        package = importlib.import_module(name)
        for public in package.__all__:
            obj = getattr(package, public)
            if inspect.isfunction(obj):
                yield f"{name}.{public}", obj


@pytest.mark.parametrize(("name", "func"), list(_public_functions()),
                         ids=lambda v: v if isinstance(v, str) else "")
def test_options_are_keyword_only(name, func):
    """Positional parameters are the data a function works on; options with defaults are keyword-only."""
    params = list(inspect.signature(func).parameters.values())
    positional_with_default = [p.name for p in params
                               if p.kind is p.POSITIONAL_OR_KEYWORD and p.default is not p.empty]
    assert len(positional_with_default) <= ALLOWED_POSITIONAL_DEFAULTS.get(name, 0), (
        f"{name}: options {positional_with_default} should be keyword-only")


#: functions whose positional defaults are part of a documented call form
ALLOWED_POSITIONAL_DEFAULTS: dict[str, int] = {
    "saddlectl.linalg.magnus6_nodes": 2,  # (t_start_s, h_s): the data, defaulting to [0, 1]
    "saddlectl.linalg.invariant_subspace": 1,  # (factors, select): numpy/scipy ordschur style
}


#: parameter names that denote a physical quantity and must carry their unit (docs/architecture.md)
BARE_PHYSICAL = {"omega", "theta", "dt", "duration", "period", "frequency", "freq", "fs", "radius",
                 "time", "t0", "tau", "h", "rate", "power", "pressure", "temperature", "mass",
                 "force_limit", "sample_rate", "wavelength", "waist"}
#: documented contracts that keep a bare name: ``simulate(model, *, omega=...)`` takes a rate, a
#: schedule, a callable or a Drive; ``t0`` of the Floquet functions is a deprecated alias of ``t0_s``
BARE_ALLOWED = {("saddlectl.simulator.simulate", "omega"), ("saddlectl.stability.floquet", "t0"),
                ("saddlectl.stability.floquet_batch", "t0"),
                ("saddlectl.stability.transition_factors", "t0")}


def _signatures():
    for name in [*PACKAGES[1:], "saddlectl.frames", "saddlectl.drive"]:
        module = importlib.import_module(name)
        for public in getattr(module, "__all__", [n for n in dir(module) if not n.startswith("_")]):
            obj = getattr(module, public)
            if inspect.isfunction(obj) and obj.__module__.startswith("saddlectl"):
                yield f"{name}.{public}", obj
            elif inspect.isclass(obj) and obj.__module__.startswith("saddlectl"):
                for attr, member in vars(obj).items():
                    if inspect.isfunction(member) and (attr == "__init__" or not attr.startswith("_")):
                        yield f"{name}.{public}.{attr}", member


def test_physical_parameters_carry_their_units():
    bare = [(name, p) for name, func in _signatures() for p in inspect.signature(func).parameters
            if p in BARE_PHYSICAL and (name, p) not in BARE_ALLOWED]
    assert not bare, f"parameters without a unit suffix: {bare}"


def test_renamed_keyword_still_works_with_a_warning():
    import numpy as np

    from saddlectl.stability import floquet

    def a(t):
        return np.array([[0.0, 1.0], [-1.0 - 0.1 * np.cos(2 * t), -0.1]])

    new = floquet(a, np.pi, t0_s=0.3)
    with pytest.warns(DeprecationWarning, match="use t0_s"):
        old = floquet(a, np.pi, t0=0.3)
    np.testing.assert_array_equal(new.multipliers, old.multipliers)
