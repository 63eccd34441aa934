"""What a fresh process imports (the command line's start-up), study kinds loaded on demand, and
pint's cache of its parsed definitions."""

import json
import os
import subprocess
import sys

import pytest
from testkit import MODELS, ROOT

from saddlectl.config import units
from saddlectl.errors import ConfigError
from saddlectl.studies.registry import BUILTIN_KINDS, kinds

KIND_MODULES = "saddlectl.studies.kinds."


def _fresh_process(code: str, cache) -> dict:
    """Run ``code`` (which prints one JSON value) in a new interpreter with its own cache directory."""
    env = {**os.environ, "SADDLECTL_CACHE_DIR": str(cache)}
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                          text=True, check=True)
    return json.loads(done.stdout.splitlines()[-1])


INFO = f"""
import json, sys
from saddlectl import load_model
model = load_model({str(MODELS / "paper_table1.yaml")!r})
model.derived(), model.imperfections()
print(json.dumps(sorted(m for m in sys.modules if m.split(".")[0] in ("sympy", "numba", "pint"))))
"""


def test_a_warm_process_derives_nothing_and_imports_neither_sympy_nor_numba_nor_pint(tmp_path):
    cold = _fresh_process(INFO, tmp_path)
    assert "sympy" in cold and "pint" in cold  # an empty cache: closed forms derived, units parsed
    assert _fresh_process(INFO, tmp_path) == []


def test_importing_the_package_imports_no_model(tmp_path):
    code = ("import json, sys, saddlectl\n"
            "print(json.dumps([m for m in ('saddlectl.model', 'numpy') if m in sys.modules]))")
    assert _fresh_process(code, tmp_path) == []


def test_get_kind_imports_only_the_module_of_that_kind(tmp_path):
    code = f"""
import json, sys
from saddlectl.errors import ConfigError
from saddlectl.studies.registry import get_kind
kind = get_kind("stability")
try:
    get_kind("nonsense")
except ConfigError as exc:
    message = str(exc)
print(json.dumps([kind.name, message, sorted(m for m in sys.modules if m.startswith({KIND_MODULES!r}))]))
"""
    name, message, loaded = _fresh_process(code, tmp_path)
    assert name == "stability"
    assert loaded == [KIND_MODULES + "stability"]
    assert message.startswith("kind: unknown study kind 'nonsense', expected one of ")
    assert message.split("expected one of ")[1].split(", ") == sorted(BUILTIN_KINDS)


def test_the_table_of_built_in_kinds_names_the_module_of_each():
    registered = kinds()
    assert set(registered) == set(BUILTIN_KINDS)
    for name, kind in registered.items():
        assert kind.compute.__module__ == KIND_MODULES + BUILTIN_KINDS[name], name


def _registry(tmp_path, monkeypatch):
    monkeypatch.setenv("SADDLECTL_CACHE_DIR", str(tmp_path))
    return units.unit_registry.__wrapped__()  # a new registry, not the session's cached one


def test_pint_definitions_are_cached_and_a_damaged_cache_is_replaced(tmp_path, monkeypatch):
    first = _registry(tmp_path, monkeypatch)
    pickles = sorted((tmp_path / "pint").glob("*.pickle"))
    assert pickles
    for path in pickles:
        path.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])  # as if half written
    damaged = _registry(tmp_path, monkeypatch)
    assert not (tmp_path / "pint").exists()  # cleared for the next process
    _registry(tmp_path, monkeypatch)
    assert sorted((tmp_path / "pint").glob("*.pickle")) == pickles
    for registry in (first, damaged):
        assert registry.Quantity("1550 nm").to("m").magnitude == pytest.approx(1.55e-6, rel=1e-15)
        assert registry.Quantity("10 mbar").to("Pa").magnitude == pytest.approx(1e3, rel=1e-15)


def test_an_unwritable_pint_cache_still_gives_a_registry(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    registry = _registry(blocker / "cache", monkeypatch)
    assert registry.Quantity("26 fg").to("kg").magnitude == pytest.approx(2.6e-17, rel=1e-15)


STRINGS = [("150 nm", "[length]", "m"), ("26 fg", "[mass]", "kg"), ("10 mbar", "[pressure]", "Pa"),
           ("293 K", "[temperature]", "K"), ("20 degC", "[temperature]", "K"), ("500 mW", "[power]", "W"),
           ("45 deg", "[]", "rad"), ("1e-9 1/Hz", "[time]", "1/Hz")]


def _fresh_table(tmp_path, monkeypatch):
    monkeypatch.setenv("SADDLECTL_CACHE_DIR", str(tmp_path))
    units.converted_strings.cache_clear()  # as in a new process


def test_converted_strings_are_pints_answers_and_serve_the_next_process(tmp_path, monkeypatch):
    _fresh_table(tmp_path, monkeypatch)
    first = [units.to_si(*s) for s in STRINGS]
    ureg = units.unit_registry()
    assert first == [ureg.Quantity(v).to(u).magnitude for v, _, u in STRINGS]  # bit for bit pint's
    _fresh_table(tmp_path, monkeypatch)
    assert len(units.converted_strings()) == len(STRINGS)
    monkeypatch.setattr(units, "_pint_to_si", None)  # pint is not asked again
    assert [units.to_si(*s) for s in STRINGS] == first


def test_the_table_never_accepts_what_pint_refuses(tmp_path, monkeypatch):
    _fresh_table(tmp_path, monkeypatch)
    assert units.to_si("150 nm", "[length]", "m") == pytest.approx(1.5e-7, rel=1e-15)
    with pytest.raises(ConfigError, match=r"particle\.mass: '150 nm' has dimension"):
        units.to_si("150 nm", "[mass]", "kg", key="particle.mass")  # same string, other dimension
    with pytest.raises(ConfigError, match="cannot parse"):
        units.to_si("150 nonsense", "[length]", "m")
    assert list(units.converted_strings()) == ["[length]|m|150 nm"]


def test_a_damaged_table_is_replaced(tmp_path, monkeypatch):
    _fresh_table(tmp_path, monkeypatch)
    units.to_si("150 nm", "[length]", "m")
    (path,) = tmp_path.glob("unit_strings_*.json")
    for damage in ("{not json", '["a list"]', '{"[length]|m|150 nm": "1e-7"}'):
        path.write_text(damage)
        _fresh_table(tmp_path, monkeypatch)
        assert units.to_si("150 nm", "[length]", "m") == pytest.approx(1.5e-7, rel=1e-15)
        pints = units.unit_registry().Quantity("150 nm").to("m").magnitude
        assert json.loads(path.read_text()) == {"[length]|m|150 nm": pints}
