"""The curated public API: documented imports work, every ``__all__`` name resolves."""

import importlib
import inspect

import pytest

PACKAGES = ["saddlectl", "saddlectl.control", "saddlectl.stability", "saddlectl.protocols",
            "saddlectl.io", "saddlectl.linalg", "saddlectl.simulator"]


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
