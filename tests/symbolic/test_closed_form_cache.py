"""The numeric closed forms served from the on-disk cache (saddlectl.symbolic.closed_form_cache)."""

import importlib.metadata
import importlib.util
import math
import types
import warnings

import numpy as np
import pytest
import sympy as sp

from saddlectl.symbolic import closed_form_cache as cfc
from saddlectl.symbolic import closed_forms as cf

PAPER_MODES = ((0, 0, 1.0), (0, 2, 0.75), (0, -2, 0.75))


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty cache directory, set through SADDLECTL_CACHE_DIR."""
    monkeypatch.setenv("SADDLECTL_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _omega_c_points():
    rng = np.random.default_rng(3)
    wx = rng.uniform(1e5, 2e6, 20)
    return np.column_stack([wx, wx * rng.uniform(1.01, 3.0, 20), rng.uniform(0.0, 1e5, 20)])


def _stiffness_points():
    rng = np.random.default_rng(4)
    return [(rng.uniform(0.1, 1.0), rng.uniform(1e-32, 1e-31), rng.uniform(5e-7, 1e-6),
             rng.uniform(1e-6, 3e-6), rng.uniform(1e-17, 5e-17), 299792458.0, 8.8541878128e-12)
            for _ in range(10)]


def _fresh_omega_c():
    return cfc.omega_c_function.__wrapped__()  # around the in-process cache, not the disk cache


def test_omega_c_from_the_cache_equals_the_sympy_expression(cache):
    exact = sp.lambdify((cf.omega_x, cf.omega_y, cf.gamma), cf.rotating_frame_closed_forms()["omega_c"],
                        "mpmath")
    written = _fresh_omega_c()
    (path,) = cache.glob("_saddlectl_closed_form_omega_c_*.py")
    assert cfc.closed_form_key("omega_c") in path.name
    read_back = _fresh_omega_c()
    for wx, wy, g in _omega_c_points():
        reference = float(exact(wx, wy, g))
        # a difference of squares of size omega_y^2 gives Omega_c^2: a few ulp of omega_y^2 / Omega_c^2
        rtol = 1e-14 * (wy / reference) ** 2
        assert written(wx, wy, g) == pytest.approx(reference, rel=rtol)
        assert read_back(wx, wy, g) == written(wx, wy, g)


def test_stiffness_from_the_cache_equals_the_sympy_expressions(cache):
    forms = cf.stiffness_closed_forms(PAPER_MODES)
    exact = sp.lambdify((cf.P, cf.re_alpha, cf.w0, cf.z_r, cf.mass, cf.c, cf.eps0),
                        [forms["omega_x2"], forms["omega_y2"], forms["omega_z2"]], "mpmath")
    function = cfc.stiffness_functions.__wrapped__(PAPER_MODES)
    assert len(list(cache.glob("_saddlectl_closed_form_stiffness_*.py"))) == 1
    for point in _stiffness_points():
        assert function(*point) == pytest.approx([float(v) for v in exact(*point)], rel=1e-14)


def test_a_warm_cache_does_not_derive_again(cache, monkeypatch):
    first = _fresh_omega_c()

    def no_sympy(*args):
        raise AssertionError("derived again although the cache file is there")

    monkeypatch.setattr(cfc, "_derive_source", no_sympy)
    assert _fresh_omega_c()(1.0, 1.7, 0.1) == first(1.0, 1.7, 0.1)


@pytest.mark.parametrize("damage", [
    "def FUNCTION(:\n",                      # not Python
    "",                                      # empty (e.g. a full disk)
    "KEY = 'another'\ndef FUNCTION(*a):\n    return 0.0\n",  # valid, but not for this key
    "import math\nKEY = {key!r}\nraise RuntimeError('half a file')\n",
    "\udcff",                                # not UTF-8
])
def test_a_damaged_cache_file_is_derived_again_and_rewritten(cache, damage):
    good = _fresh_omega_c()
    (path,) = cache.glob("_saddlectl_closed_form_omega_c_*.py")
    text = path.read_text()
    path.write_bytes(damage.format(key=cfc.closed_form_key("omega_c")).encode("utf-8", "surrogateescape"))
    recovered = _fresh_omega_c()
    assert recovered(1.0, 1.7, 0.1) == good(1.0, 1.7, 0.1)
    assert path.read_text() == text


def test_the_key_follows_the_modes_and_the_derivation(monkeypatch, tmp_path):
    base = cfc.closed_form_key("stiffness", PAPER_MODES)
    assert base == cfc.closed_form_key("stiffness", PAPER_MODES)
    assert base != cfc.closed_form_key("stiffness", ((0, 0, 1.0), (0, 2, 0.75), (0, -2, 0.7500001)))
    assert base != cfc.closed_form_key("stiffness", ((0, 0, 1.0), (0, 2, 0.75j), (0, -2, 0.75)))
    assert base != cfc.closed_form_key("stiffness", ((0, 0, 1.0), (1, 2, 0.75), (0, -2, 0.75)))
    assert base != cfc.closed_form_key("omega_c", PAPER_MODES)

    real_version = importlib.metadata.version
    monkeypatch.setattr(importlib.metadata, "version",
                        lambda name: "0.0.1" if name == "sympy" else real_version(name))
    assert cfc.closed_form_key("stiffness", PAPER_MODES) != base
    monkeypatch.undo()

    edited = tmp_path / "closed_forms.py"
    edited.write_text(cf.__spec__.loader.get_source(cf.__name__) + "\n# a change of the derivation\n")
    real_find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: (
        types.SimpleNamespace(origin=str(edited)) if name == cf.__name__ else real_find_spec(name)))
    assert cfc.closed_form_key("stiffness", PAPER_MODES) != base


def test_an_unwritable_cache_warns_and_still_serves(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("SADDLECTL_CACHE_DIR", str(blocker / "cache"))
    with pytest.warns(RuntimeWarning, match="cannot write the closed-form cache file"):
        function = _fresh_omega_c()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert math.isclose(function(1.0, 1.7, 0.1), float(sp.lambdify(
            (cf.omega_x, cf.omega_y, cf.gamma), cf.rotating_frame_closed_forms()["omega_c"])(1.0, 1.7, 0.1)),
            rel_tol=1e-14)
