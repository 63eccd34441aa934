"""Summary entries read back from a results dataset: texts, numbers and lists of numbers.

A kind's ``summarize(ds)`` works from the stored dataset alone; :func:`summary_value` turns one of
its variables (or a selection of one) into what ``summary.json`` holds, and :func:`summary_entries`
names several of them at once (the entries of one recovery, one Monte Carlo point, one grid point).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import xarray as xr

__all__ = ["summary_entries", "summary_value"]


def summary_value(da: xr.DataArray) -> str | float | list[float]:
    """A variable as a summary entry: a text, a number, or a list of numbers (NaN kept).

    Parameters
    ----------
    da : xarray.DataArray
        A scalar (text, as stored or read back from NetCDF, or number) or a one-dimensional
        array of numbers.
    """
    if da.ndim:
        return [float(v) for v in da.values]
    return str(da.values) if da.dtype.kind in "USO" else float(da.values)


def summary_entries(ds: xr.Dataset, fields: Mapping[str, str] | Sequence[str]) -> dict:
    """``{entry: summary_value(ds[variable])}`` of several variables (of a selection of ``ds``).

    Parameters
    ----------
    ds : xarray.Dataset
        The dataset, e.g. ``ds.sel(recovery="naive")`` or ``ds.isel(mc_point=0)``.
    fields : mapping of str to str, or sequence of str
        Entry name -> variable (or coordinate) name, in the order of the entries; a sequence names
        entries after their variables.
    """
    names = fields if isinstance(fields, Mapping) else {name: name for name in fields}
    return {entry: summary_value(ds[variable]) for entry, variable in names.items()}
