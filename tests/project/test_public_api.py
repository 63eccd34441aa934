"""The curated public API: documented imports work, every ``__all__`` name resolves."""

import ast
import importlib
import importlib.util
import inspect
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGES = ["saddlectl", "saddlectl.control", "saddlectl.stability", "saddlectl.protocols",
            "saddlectl.io", "saddlectl.linalg", "saddlectl.linear", "saddlectl.simulator",
            "saddlectl.quantum", "saddlectl.calibration"]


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


def test_removed_spellings_are_gone():
    """The pre-1.0 aliases were removed (CHANGELOG): the old spellings are no attributes any more."""
    import saddlectl.stability as stability
    from saddlectl.io import fixed_point
    from saddlectl.protocols import optimal

    for module, old in ((stability, "linearisation"), (stability, "LabLinearisation"),
                        (fixed_point, "quantise_design"), (optimal, "OptimisationResult"),
                        (stability, "batch_floquet"), (stability, "BatchFloquet")):
        with pytest.raises(AttributeError, match=old):
            getattr(module, old)


#: the most names a face exports (issue 27: control <= ~25, quantum <= ~20, the others small)
FACE_LIMITS = {"saddlectl": 12, "saddlectl.control": 25, "saddlectl.quantum": 20,
               "saddlectl.stability": 20, "saddlectl.protocols": 15, "saddlectl.io": 20,
               "saddlectl.linalg": 12, "saddlectl.linear": 12, "saddlectl.simulator": 8,
               "saddlectl.calibration": 10}


@pytest.mark.parametrize("name", PACKAGES)
def test_faces_are_small(name):
    assert set(FACE_LIMITS) == set(PACKAGES)
    exported = importlib.import_module(name).__all__
    assert len(exported) <= FACE_LIMITS[name], f"{name} exports {len(exported)} names"


LAZY_FACES = ["saddlectl", "saddlectl.control", "saddlectl.io", "saddlectl.linear", "saddlectl.protocols",
              "saddlectl.simulator", "saddlectl.stability"]


@pytest.mark.parametrize("name", LAZY_FACES)
def test_typed_imports_declare_the_lazy_exports(name):
    """A lazy face serves exactly the names of its ``if TYPE_CHECKING:`` imports (what type checkers see)."""
    package = importlib.import_module(name)
    served = set(package._WHERE)
    eager = {n for n in package.__all__ if n in vars(package) and n not in served}
    assert served | eager == set(package.__all__), name
    for public, module in package._WHERE.items():
        assert getattr(importlib.import_module(module), public) is getattr(package, public)


def test_importing_the_faces_imports_no_heavy_module():
    code = ("import sys, saddlectl, saddlectl.control, saddlectl.stability, saddlectl.protocols, "
            "saddlectl.io, saddlectl.simulator; "
            "print(sorted(m for m in ('cvxpy', 'numba', 'casadi') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


PUBLIC_NAMES = Path(__file__).parents[1] / "typing" / "public_names.py"


def test_the_typing_file_imports_every_public_name():
    """``tests/typing/public_names.py`` (checked by mypy in CI) imports exactly every face's ``__all__``."""
    imported: dict[str, list[str]] = {}
    for node in ast.parse(PUBLIC_NAMES.read_text()).body:
        if isinstance(node, ast.ImportFrom):
            imported.setdefault(node.module, []).extend(a.name for a in node.names)
    assert {m: sorted(v) for m, v in imported.items()} == {
        name: sorted(importlib.import_module(name).__all__) for name in PACKAGES}


@pytest.mark.skipif(shutil.which("mypy") is None and importlib.util.find_spec("mypy") is None,
                    reason="mypy is in the test extra")
def test_mypy_rejects_a_name_a_face_does_not_export(tmp_path):
    """The CI check fails for a public name that does not exist (the face has no visible __getattr__)."""
    probe = tmp_path / "probe.py"
    probe.write_text("from saddlectl.control import periodic_care\n"
                     "from saddlectl.control import no_such_design\n")
    root = Path(__file__).parents[2]
    out = subprocess.run([sys.executable, "-m", "mypy", "--config-file",
                          str(root / "tests" / "typing" / "mypy.ini"), "--cache-dir",
                          str(tmp_path / "cache"), str(probe)],
                         capture_output=True, text=True, cwd=root)
    assert out.returncode == 1
    assert 'Module "saddlectl.control" has no attribute "no_such_design"' in out.stdout
    assert "periodic_care" not in out.stdout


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
    "saddlectl.stability.floquet_batch": 1,  # (A, period_s): the data; no periods for systems
}


#: parameter names that denote a physical quantity and must carry their unit (docs/architecture.md)
BARE_PHYSICAL = {"omega", "theta", "dt", "duration", "period", "frequency", "freq", "fs", "radius",
                 "time", "t0", "tau", "h", "rate", "power", "pressure", "temperature", "mass",
                 "force_limit", "sample_rate", "wavelength", "waist"}
#: documented contracts that keep a bare name: ``simulate(model, *, omega=...)`` takes a rate, a
#: schedule, a callable or a Drive
BARE_ALLOWED = {("saddlectl.simulator.simulate", "omega")}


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


def test_removed_keyword_is_refused():
    import numpy as np

    from saddlectl.stability import floquet

    def a(t):
        return np.array([[0.0, 1.0], [-1.0 - 0.1 * np.cos(2 * t), -0.1]])

    assert floquet(a, np.pi, t0_s=0.3).multipliers.shape == (2,)
    with pytest.raises(TypeError, match="t0"):
        floquet(a, np.pi, t0=0.3)
