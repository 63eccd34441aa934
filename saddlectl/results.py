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

__all__ = ["MappingResult", "dataset_variable"]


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
