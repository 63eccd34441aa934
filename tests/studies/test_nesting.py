"""Nested results along a dimension (saddlectl.studies.nesting), not name__key variables."""

import numpy as np
import pytest
import xarray as xr

from saddlectl.errors import SaddlectlError
from saddlectl.io.datasets import read_dataset, write_dataset
from saddlectl.studies.nesting import stack_named, unstack_named


def _check(n, survival, label):
    return xr.Dataset({"std_m": (("time",), np.arange(n, dtype=float), {"units": "m"})},
                      coords={"time": ("time", np.arange(n, dtype=float), {"units": "s"})},
                      attrs={"survival_fraction": survival, "label": label, "t_s": 2.0})


def test_stack_and_unstack_round_trip_through_netcdf(tmp_path):
    ds = stack_named({"ramp": _check(3, 1.0, "r"), "switch": _check(2, 0.5, "s")}, "protocol",
                     attr_units={"t_s": "s"})
    assert ds["std_m"].dims == ("protocol", "time")
    np.testing.assert_array_equal(ds["std_m"].sel(protocol="switch").values, [0.0, 1.0, np.nan])
    np.testing.assert_array_equal(ds["survival_fraction"].values, [1.0, 0.5])
    assert ds["std_m"].attrs["units"] == "m" and ds["time"].attrs["units"] == "s"
    assert ds["t_s"].attrs["units"] == "s" and ds["protocol"].attrs["units"] == "1"
    assert not any("__" in str(v) for v in ds.variables)
    back = read_dataset(write_dataset(ds, tmp_path / "nested.nc"))
    one = unstack_named(back, "protocol", "switch")
    assert str(one["label"].values) == "s" and float(one["survival_fraction"]) == 0.5


def test_refusals():
    with pytest.raises(SaddlectlError, match="no dataset"):
        stack_named({}, "protocol")
    with pytest.raises(SaddlectlError, match="'time' is already a dimension"):
        stack_named({"a": _check(2, 1.0, "a")}, "time")
