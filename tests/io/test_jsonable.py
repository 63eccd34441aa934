"""The one JSON codec (saddlectl.io.jsonable)."""

import json
import math

import numpy as np
import pytest

from saddlectl.io.jsonable import to_json, to_jsonable


def test_numpy_values_become_plain_json():
    value = {"a": np.float64(1.5), 2: np.arange(3), "b": (np.bool_(True), np.int32(4)),
             "z": np.array([1 + 2j]), "c": np.complex128(3 - 1j), "s": np.str_("x")}
    out = to_jsonable(value)
    assert out == {"a": 1.5, "2": [0, 1, 2], "b": [True, 4], "z": {"real": [1.0], "imag": [2.0]},
                   "c": {"real": 3.0, "imag": -1.0}, "s": "x"}
    assert type(out["a"]) is float and type(out["b"][1]) is int
    json.dumps(out, allow_nan=False)


def test_nonfinite():
    values = [math.nan, np.inf, -np.inf, 1.0]
    assert to_jsonable(values) == [None, None, None, 1.0]
    assert to_jsonable(values, nonfinite="string") == ["nan", "inf", "-inf", 1.0]
    assert to_json(np.array(values), nonfinite="string") == '["nan", "inf", "-inf", 1.0]'
    with pytest.raises(ValueError, match="nonfinite: got 'nan', expected 'null' or 'string'"):
        to_jsonable(values, nonfinite="nan")


def test_to_json_is_strict():
    with pytest.raises(TypeError):
        to_json({"x": object()})
    assert to_json({"k": [1, 2]}, indent=1) == '{\n "k": [\n  1,\n  2\n ]\n}'
