"""Nested results as a dimension, not as ``name__key`` variables.

A kind that computes the same result for several named things (protocols, recoveries, designs)
stores them along one dimension named after what they are, with the names as its coordinate:
:func:`stack_named` turns ``{name: Dataset}`` into one Dataset (the variables of every name, NaN
where a name lacks a variable or a shorter axis; per-name scalar attributes become variables along
that dimension), and :func:`unstack_named` gives back the Dataset of one name. NetCDF stores it
as it is, and ``ds.sel(protocol="ramp")`` replaces the prefix arithmetic of flattened names.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import xarray as xr

from saddlectl.errors import SaddlectlError

__all__ = ["stack_named", "unstack_named"]


def _scalar(value) -> bool:
    return isinstance(value, bool | int | float | str | np.number | np.bool_)


def stack_named(datasets: Mapping[str, xr.Dataset], dim: str, *,
                attr_units: Mapping[str, str] | None = None) -> xr.Dataset:
    """Stack per-name datasets along a new dimension ``dim`` (coordinate: the names).

    Parameters
    ----------
    datasets : mapping of str to xarray.Dataset
        The result of each name (at least one); their variables keep their ``units``.
    dim : str
        The new dimension, e.g. ``"protocol"``; it must not be a dimension of any dataset.
    attr_units : mapping of str to str, optional
        Units of the scalar attributes that become variables (default "1").

    Returns
    -------
    xarray.Dataset
        Every variable with ``dim`` first; the datasets' scalar attributes become variables along
        ``dim``; coordinates and variables keep their attributes (those of the first name).

    Raises
    ------
    SaddlectlError
        No dataset, or ``dim`` already used.
    """
    if not datasets:
        raise SaddlectlError("stack_named: no dataset to stack")
    names = list(datasets)
    if any(dim in ds.dims for ds in datasets.values()):
        raise SaddlectlError(f"stack_named: {dim!r} is already a dimension of a dataset")
    parts = []
    for name in names:
        ds = datasets[name]
        extra = {k: ((), v, {"units": (attr_units or {}).get(k, "1")}) for k, v in ds.attrs.items()
                 if _scalar(v) and k not in ds.variables}
        parts.append(ds.assign(extra).drop_attrs(deep=False).expand_dims({dim: [name]}))
    out = xr.concat(parts, dim=dim, join="outer", data_vars="all", coords="different",
                    compat="equals", combine_attrs="drop")
    out[dim].attrs["units"] = "1"
    for var in out.variables:
        if var == dim:
            continue
        for part in parts:
            if var in part and "units" in part[var].attrs:
                out[var].attrs = dict(part[var].attrs)
                break
    return out


def unstack_named(ds: xr.Dataset, dim: str, name: str) -> xr.Dataset:
    """The dataset of one name of :func:`stack_named` (variables that are all NaN there dropped).

    Raises
    ------
    KeyError
        ``name`` is not on ``dim``.
    """
    one = ds.sel({dim: name}).drop_vars(dim)
    empty = [v for v in one.data_vars if one[v].dtype.kind == "f" and bool(np.isnan(one[v]).all())]
    return one.drop_vars(empty)
