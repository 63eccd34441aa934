"""Public names of a package imported on first use (PEP 562), declared once as typed imports.

A package face lists what it exports in an ``if TYPE_CHECKING:`` block of plain imports, which type
checkers and IDEs read as the package's names::

    from typing import TYPE_CHECKING

    if TYPE_CHECKING:
        from saddlectl.control.riccati import periodic_care

    __all__ = ["periodic_care"]

    if not TYPE_CHECKING:
        __getattr__, __dir__ = lazy_exports(__name__, globals())

At run time :func:`lazy_exports` reads the same block from the package's source and imports a name
from its module on first use, so that importing the package stays cheap (some modules pull in
cvxpy, numba or CasADi). The table it builds is the package's ``_WHERE`` (public name -> module),
which the documentation reads. A type checker does not see the module ``__getattr__`` (it sits
under ``if not TYPE_CHECKING``), so importing a name the block does not declare is a type error.
"""

from __future__ import annotations

import ast
import importlib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any


def typed_imports(source: str) -> dict[str, str]:
    """Public name -> module of the ``from M import name`` lines in a top-level ``if TYPE_CHECKING:``.

    Parameters
    ----------
    source : str
        The source of a package ``__init__``.

    Returns
    -------
    dict of str to str
        In the order of the block; ``from M import name as alias`` maps ``alias`` to ``"M:name"``.
    """
    where: dict[str, str] = {}
    for node in ast.parse(source).body:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            for statement in node.body:
                if isinstance(statement, ast.ImportFrom) and statement.module and statement.level == 0:
                    for alias in statement.names:
                        where[alias.asname or alias.name] = (
                            statement.module if alias.asname in (None, alias.name)
                            else f"{statement.module}:{alias.name}")
    return where


def lazy_exports(package: str, where_or_namespace: Mapping[str, Any],
                 namespace: dict[str, Any] | None = None,
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """Module ``__getattr__`` and ``__dir__`` serving the names of the package's typed imports.

    ``lazy_exports(__name__, globals())`` reads the names from the face's ``if TYPE_CHECKING:``
    block (:func:`typed_imports`). ``lazy_exports(__name__, where, globals())`` takes an explicit
    table instead, for a face not yet written with typed imports (type checkers cannot see its
    names).

    Parameters
    ----------
    package : str
        The package's ``__name__`` (for the messages).
    where_or_namespace : dict
        The package's ``globals()`` (its ``__file__`` is read), or the table public name -> module.
    namespace : dict, optional
        The package's ``globals()`` when a table is given. A resolved name is cached there, and
        the table is stored as ``_WHERE``.

    Returns
    -------
    (__getattr__, __dir__)
    """
    if namespace is None:  # lazy_exports(__name__, globals()): the face's own typed imports
        namespace = where_or_namespace  # type: ignore[assignment]
        where = typed_imports(Path(namespace["__file__"]).read_text(encoding="utf-8"))
    else:
        where = dict(where_or_namespace)
    namespace["_WHERE"] = where

    def __getattr__(name: str) -> Any:
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module, _, original = module.partition(":")
        value = getattr(importlib.import_module(module), original or name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(where))

    return __getattr__, __dir__
