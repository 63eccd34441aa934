"""A dataset's variables as summary entries (saddlectl.studies.summaries)."""

import json

import numpy as np
import xarray as xr

from saddlectl.studies.summaries import summary_entries, summary_value


def test_summary_values_of_texts_numbers_and_series_survive_netcdf(tmp_path):
    """Texts stay texts (as stored and as read back from NetCDF, where they are objects), numbers
    become floats and one-dimensional series lists of floats with NaN kept."""
    ds = xr.Dataset({"label": (("run",), np.array(["a", "bb"])),
                     "rate": (("run",), np.array([1.5, np.nan])),
                     "count": (("run",), np.array([3, 4])),
                     "series": (("run", "t"), np.array([[1.0, 2.0], [np.nan, 4.0]]))},
                    coords={"run": ["first", "second"]})
    path = tmp_path / "d.nc"
    ds.to_netcdf(path)
    for data in (ds, xr.open_dataset(path)):
        second = data.sel(run="second")
        assert summary_value(second["label"]) == "bb" and summary_value(second["run"]) == "second"
        assert summary_value(second["count"]) == 4.0 and isinstance(summary_value(second["count"]), float)
        assert np.isnan(summary_value(second["rate"]))
        series = summary_value(second["series"])
        assert np.isnan(series[0]) and series[1:] == [4.0]
        entries = summary_entries(data.sel(run="first"), {"name": "label", "values": "series"})
        assert list(entries) == ["name", "values"] and json.dumps(entries) == (
            '{"name": "a", "values": [1.0, 2.0]}')
        assert summary_entries(data.isel(run=0), ["rate", "count"]) == {"rate": 1.5, "count": 3.0}
