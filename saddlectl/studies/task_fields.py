"""The results of a kind's tasks as arrays: one array per field, a failed task filled in.

A task function of a sweep returns a dict of fields (numbers, lists, status texts);
:func:`gather_fields` stacks the results of a set of tasks field by field in the order of their
keys, and gives a task that raised (a :class:`~saddlectl.studies.executors.TaskFailure`) the
fill values and, in its ``status`` field, ``"failed: task <Type: message>"`` (a
:class:`~saddlectl.errors.PointStatus` text); :func:`gather_variables` makes them dataset
variables with their units, as a table of :class:`FieldSpec` describes them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from saddlectl.errors import PointStatus
from saddlectl.studies.executors import TaskFailure

__all__ = ["FieldSpec", "gather_fields", "gather_variables"]


def gather_fields(results: Mapping[str, Any], keys: Sequence[str], fill: Mapping[str, Any], *,
                  shape: tuple[int, ...] | None = None) -> dict[str, np.ndarray]:
    """Stack the dict results of the tasks ``keys`` field by field.

    Parameters
    ----------
    results : mapping of str to dict or TaskFailure
        What :meth:`~saddlectl.studies.registry.StudyContext.map` returned.
    keys : sequence of str
        The tasks, in the (C) order of the leading ``shape``.
    fill : mapping of str to value
        The fields to stack and the value of each for a failed task: a scalar or a sequence (its
        shape is the field's trailing shape); its type sets the array's (float, bool or str).
        A ``status`` field gets the failure's text instead (broadcast to the fill's shape).
    shape : tuple of int, optional
        Leading shape (default ``(len(keys),)``).

    Returns
    -------
    dict of str to ndarray
        ``shape + shape(fill[field])`` arrays, one per field.
    """
    shape = (len(keys),) if shape is None else tuple(shape)
    out = {}
    for name, default in fill.items():
        default = np.asarray(default)
        dtype = str if default.dtype.kind == "U" else default.dtype
        rows = []
        for key in keys:
            result = results[key]
            if not isinstance(result, TaskFailure):
                rows.append(result[name])
            elif name == "status":
                rows.append(np.full(default.shape, PointStatus.FAILED.describe(f"task {result.message}")))
            else:
                rows.append(default)
        out[name] = np.array(rows, dtype=dtype).reshape(shape + default.shape)
    return out


class FieldSpec(NamedTuple):
    """How one field of a task's results becomes a dataset variable (see :func:`gather_variables`).

    Attributes
    ----------
    dims : tuple of str
        The field's own dimensions (after the tasks' dimensions).
    units : str
        The variable's ``units``.
    long_name : str or None
        Its ``long_name`` (none if None).
    fill : float, bool or str
        The value of a failed task (a ``status`` field gets the failure's text).
    """

    dims: tuple[str, ...]
    units: str
    long_name: str | None = None
    fill: Any = math.nan


def gather_variables(results: Mapping[str, Any], keys: Sequence[str], specs: Mapping[str, FieldSpec], *,
                     dims: tuple[str, ...], sizes: Mapping[str, int] | None = None,
                     prefix: str = "") -> dict[str, tuple]:
    """The fields of the tasks ``keys`` as dataset variables ``prefix + name``.

    Parameters
    ----------
    results, keys
        As for :func:`gather_fields`.
    specs : mapping of str to FieldSpec
        The fields and how each becomes a variable.
    dims : tuple of str
        The tasks' dimensions (``keys`` in their C order).
    sizes : mapping of str to int
        Sizes of the tasks' dimensions and of the fields' own ones.
    prefix : str
        Prefix of the variable names.

    Returns
    -------
    dict of str to (dims, ndarray, attrs)
        Ready for :class:`xarray.Dataset`.
    """
    sizes = {dims[0]: len(keys)} if sizes is None else dict(sizes)
    fill = {name: np.full(tuple(sizes[d] for d in spec.dims), spec.fill) for name, spec in specs.items()}
    fields = gather_fields(results, keys, fill, shape=tuple(sizes[d] for d in dims))
    out = {}
    for name, spec in specs.items():
        attrs = {"units": spec.units} if spec.long_name is None else {"units": spec.units,
                                                                        "long_name": spec.long_name}
        out[prefix + name] = ((*dims, *spec.dims), fields[name], attrs)
    return out
