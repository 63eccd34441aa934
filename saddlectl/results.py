"""A base for result classes that are also read like the dicts they replace, and the form in which
result classes give dataset variables.

A result is a frozen dataclass with named, documented fields; :class:`MappingResult` lets
``result["key"]``, ``result.get("key")``, ``"key" in result`` and ``dict(result)`` keep working for
code (and JSON writers) that took the former dict. Fields that are ``None`` and not listed in
``_ALWAYS`` are left out of the mapping (they did not exist in the dict either).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping
from typing import Any, ClassVar

import numpy as np

__all__ = ["MappingResult", "dataset_variable", "padded"]


def dataset_variable(dims, values, units: str = "1", long_name: str | None = None) -> tuple:
    """A dataset variable as ``xarray.Dataset`` takes it: ``(dims, values, attributes)``.

    Parameters
    ----------
    dims : str or tuple of str
        Its dimensions.
    values : array_like
        Its values, in SI units.
    units : str
        The ``units`` attribute (``"1"``: dimensionless).
    long_name : str, optional
        The ``long_name`` attribute (none if not given).
    """
    return (dims, values, {"units": units} | ({"long_name": long_name} if long_name else {}))


def padded(arrays, fill=np.nan) -> np.ndarray:
    """Stack arrays along a new first axis, the first axis of the shorter ones padded with ``fill``
    (series of different lengths as one dataset variable, e.g. one per protocol or recovery).

    Parameters
    ----------
    arrays : sequence of array_like
        At least one; the same shape after their first axis.
    fill : scalar
        The value after the end of a shorter array (NaN: matplotlib draws nothing there).

    Returns
    -------
    numpy.ndarray
        ``(len(arrays), longest, *trailing shape)``.
    """
    arrays = [np.asarray(a) for a in arrays]
    dtype = np.result_type(*arrays, np.asarray(fill))
    out = np.full((len(arrays), max(a.shape[0] for a in arrays), *arrays[0].shape[1:]), fill, dtype=dtype)
    for i, a in enumerate(arrays):
        out[i, :a.shape[0]] = a
    return out


class MappingResult(Mapping):
    """Mixin for frozen dataclasses: the fields as a read-only mapping."""

    #: fields present in the mapping even when None
    _ALWAYS: ClassVar[tuple[str, ...]] = ()

    def _present(self) -> list[str]:
        return [f.name for f in dataclasses.fields(self)
                if f.name in self._ALWAYS or getattr(self, f.name) is not None]

    def __getitem__(self, key: str) -> Any:
        if key in self._present():
            return getattr(self, key)
        raise KeyError(key)

    def __iter__(self) -> Iterator[str]:
        return iter(self._present())

    def __len__(self) -> int:
        return len(self._present())
