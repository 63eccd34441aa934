"""Deprecated aliases of renamed public names (kept for one release, with a DeprecationWarning)."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from typing import Any


def renamed_names(renames: Mapping[str, str], namespace: dict[str, Any],
                  module: str) -> Callable[[str], Any]:
    """A module ``__getattr__`` that serves old names of renamed objects with a warning.

    Parameters
    ----------
    renames : mapping of str to str
        Old name -> new name (both in ``namespace``).
    namespace : dict
        The module's ``globals()``.
    module : str
        The module's ``__name__`` (for the messages).
    """

    def __getattr__(name: str) -> Any:
        if name in renames:
            warnings.warn(f"{module}.{name} is deprecated (US spelling); use {renames[name]}",
                          DeprecationWarning, stacklevel=2)
            return namespace[renames[name]]
        raise AttributeError(f"module {module!r} has no attribute {name!r}")

    return __getattr__


def renamed_keyword(new_value: Any, old_value: Any, *, old: str, new: str, default: Any) -> Any:
    """The value of a keyword renamed from ``old`` to ``new`` (``old_value`` None: not given)."""
    if old_value is None:
        return new_value
    if new_value != default:
        raise TypeError(f"give {new} only (the deprecated {old} was given too)")
    warnings.warn(f"the keyword {old} is deprecated (units in names); use {new}",
                  DeprecationWarning, stacklevel=3)
    return old_value
