"""Task results as arrays (saddlectl.studies.task_fields)."""

import math

import numpy as np

from saddlectl.studies.executors import TaskFailure
from saddlectl.studies.task_fields import FieldSpec, gather_fields, gather_variables

RESULTS = {
    "a": {"value": 1.5, "row": [1.0, 2.0], "ok": True, "status": "ok"},
    "b": TaskFailure("b", "ValueError: negative x"),
    "c": {"value": 3.5, "row": [5.0, 6.0], "ok": True, "status": "failed: no saddle"},
    "d": {"value": 4.5, "row": [7.0, 8.0], "ok": False, "status": "ok"},
}


def test_fields_are_stacked_in_key_order_with_failures_filled():
    out = gather_fields(RESULTS, ["a", "b", "c", "d"],
                        {"value": math.nan, "row": [math.nan] * 2, "ok": False, "status": ""},
                        shape=(2, 2))
    assert out["value"].shape == (2, 2) and out["row"].shape == (2, 2, 2)
    np.testing.assert_array_equal(out["value"], [[1.5, np.nan], [3.5, 4.5]])
    np.testing.assert_array_equal(out["row"][0, 1], [np.nan, np.nan])
    assert out["ok"].dtype == bool and out["ok"].tolist() == [[True, False], [True, False]]
    assert out["status"].tolist() == [["ok", "failed: task ValueError: negative x"],
                                      ["failed: no saddle", "ok"]]
    # a row of statuses: the failure's text in every entry
    rows = gather_fields(RESULTS, ["b"], {"status": ["", ""]})
    assert rows["status"].tolist() == [["failed: task ValueError: negative x"] * 2]


def test_variables_carry_dims_and_attributes():
    specs = {"value": FieldSpec((), "m", "a length"), "row": FieldSpec(("axis",), "1"),
             "status": FieldSpec((), "1", fill="")}
    data = gather_variables(RESULTS, ["a", "b"], specs, dims=("case",), sizes={"case": 2, "axis": 2},
                            prefix="mc_")
    assert list(data) == ["mc_value", "mc_row", "mc_status"]
    dims, values, attrs = data["mc_row"]
    assert dims == ("case", "axis") and values.shape == (2, 2) and attrs == {"units": "1"}
    assert data["mc_value"][2] == {"units": "m", "long_name": "a length"}
    assert data["mc_status"][1].tolist() == ["ok", "failed: task ValueError: negative x"]
