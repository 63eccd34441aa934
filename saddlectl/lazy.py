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
from collections.abc import Callable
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
        In the order of the block (``import name as alias`` maps the alias).
    """
    where: dict[str, str] = {}
    for node in ast.parse(source).body:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            for statement in node.body:
                if isinstance(statement, ast.ImportFrom) and statement.module and statement.level == 0:
                    for alias in statement.names:
                        where[alias.asname or alias.name] = statement.module
    return where


def lazy_exports(package: str, namespace: dict[str, Any]
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """Module ``__getattr__`` and ``__dir__`` serving the names of the package's typed imports.

    Parameters
    ----------
    package : str
        The package's ``__name__`` (for the messages).
    namespace : dict
        The package's ``globals()`` (its ``__file__`` is read); a resolved name is cached there,
        and the table of :func:`typed_imports` is stored as ``_WHERE``.

    Returns
    -------
    (__getattr__, __dir__)
    """
    where = typed_imports(Path(namespace["__file__"]).read_text(encoding="utf-8"))
    namespace["_WHERE"] = where

    def __getattr__(name: str) -> Any:
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(where))

    return __getattr__, __dir__
