"""Local intersphinx inventories: links to numpy, scipy, xarray, matplotlib, python-control, CasADi
and the Python standard library without network.

The build cannot download the libraries' ``objects.inv`` (it reaches package registries only), so
this extension writes one inventory per library at build time (``config-inited``) to
``docs/_generated/intersphinx/<key>.inv`` (gitignored), and ``conf.py`` points
``intersphinx_mapping`` at those files: nothing is fetched, the build is deterministic.

Each inventory holds the names listed in :data:`LIBRARIES` -- the names the documentation refers to,
and a few more a docstring would naturally name. Every name is looked up in the *installed*
package (a name that does not exist fails the build), which also gives its role (class, function,
method, module, data) and its defining path (``xarray.core.dataset.Dataset``,
``casadi.casadi.Function``): autodoc writes signatures with the defining path, so that path is an
entry too when it has no private component and lies in the same package. The page of each name
follows the documented URL scheme of its project (checked on real pages of each site):

* numpy: ``reference/generated/numpy.ndarray.html``; the random generator's names live on
  ``reference/random/generator.html`` and ``reference/random/bit_generators/generated/``;
* scipy: ``reference/generated/scipy.linalg.expm.html``;
* xarray: ``generated/xarray.Dataset.html``;
* matplotlib: ``api/_as_gen/matplotlib.pyplot.figure.html``;
* python-control: ``generated/control.lqr.html``;
* CasADi: one page, ``python-api/``, with Sphinx anchors by module path (``#casadi.casadi.<name>``;
  the page is checked, the anchor form only from links into it: a wrong anchor opens the page top);
* Python: ``library/pathlib.html#pathlib.Path`` (one page per module).

A reference to one of these libraries that is not in its inventory is reported by the build
(``nitpicky``); add the name to :data:`LIBRARIES`. A reference written with the conventional
module alias (``np.ndarray`` in a string annotation) is resolved as the full name.

Sphinx is imported by the hooks only: the tables and the inventory writer work without it (the
test suite checks them without the docs extra).
"""

from __future__ import annotations

import importlib
import inspect
import platform
import zlib
from dataclasses import dataclass
from pathlib import Path

#: where the inventories are written, relative to the documentation source directory
INVENTORY_DIR = Path("_generated") / "intersphinx"


@dataclass(frozen=True)
class Library:
    """One linked project: its documentation site and the names linked into it."""

    key: str  # the intersphinx name (``:py:class:`numpy:numpy.ndarray``` also works)
    project: str
    package: str | None  # import name; None: names of several modules (the standard library)
    url: str  # base URL of the documentation, ending with "/"
    names: tuple[str, ...]
    pages: tuple[tuple[str, str], ...] = ()  # (name, page) where the scheme's page is not it
    scheme: str = "{name}.html"  # page of a name, relative to ``url``
    alias: str | None = None  # the conventional module alias (``np``)

    def page(self, name: str) -> str:
        """The page of ``name`` relative to :attr:`url`, with the anchor Sphinx gives it."""
        special = dict(self.pages)
        module, _, last = name.rpartition(".")
        page = special.get(name, self.scheme.format(name=name, module=module, last=last))
        return page if "#" in page else f"{page}#{name}"

    @property
    def roots(self) -> tuple[str, ...]:
        """The top-level modules of the linked names (``conf.py`` makes their references strict)."""
        return tuple(sorted({name.partition(".")[0] for name in self.names}))

    def inventory_path(self, srcdir: Path) -> Path:
        return srcdir / INVENTORY_DIR / f"{self.key}.inv"


LIBRARIES: tuple[Library, ...] = (
    Library("numpy", "NumPy", "numpy", "https://numpy.org/doc/stable/",
            names=("numpy.ndarray", "numpy.random.Generator", "numpy.random.default_rng",
                   "numpy.random.SeedSequence"),
            pages=(("numpy.random.Generator", "reference/random/generator.html#numpy.random.Generator"),
                   ("numpy.random.default_rng",
                    "reference/random/generator.html#numpy.random.default_rng"),
                   ("numpy.random.SeedSequence",
                    "reference/random/bit_generators/generated/numpy.random.SeedSequence.html")),
            scheme="reference/generated/{name}.html", alias="np"),
    Library("scipy", "SciPy", "scipy", "https://docs.scipy.org/doc/scipy/",
            names=("scipy.linalg.expm", "scipy.linalg.matrix_balance", "scipy.linalg.ordqz",
                   "scipy.linalg.solve_continuous_are", "scipy.linalg.solve_discrete_are",
                   "scipy.integrate.solve_ivp", "scipy.signal.welch"),
            scheme="reference/generated/{name}.html"),
    Library("xarray", "xarray", "xarray", "https://docs.xarray.dev/en/stable/",
            names=("xarray.Dataset", "xarray.DataArray", "xarray.open_dataset"),
            scheme="generated/{name}.html", alias="xr"),
    Library("matplotlib", "Matplotlib", "matplotlib", "https://matplotlib.org/stable/",
            names=("matplotlib.figure.Figure", "matplotlib.pyplot.figure", "matplotlib.pyplot.subplots"),
            scheme="api/_as_gen/{name}.html"),
    Library("control", "python-control", "control", "https://python-control.readthedocs.io/en/stable/",
            names=("control.StateSpace", "control.lqr", "control.dlqr"),
            scheme="generated/{name}.html"),
    Library("casadi", "CasADi", "casadi", "https://web.casadi.org/",
            names=("casadi.Function", "casadi.SX", "casadi.MX", "casadi.DM", "casadi.Opti"),
            scheme="python-api/#casadi.casadi.{last}", alias="ca"),
    Library("python", "Python", None, "https://docs.python.org/3/",
            names=("argparse.ArgumentParser", "collections.abc.Callable", "collections.abc.Iterable",
                   "collections.abc.Iterator", "collections.abc.Mapping", "collections.abc.Sequence",
                   "enum.Enum", "enum.StrEnum", "os.replace", "pathlib.Path"),
            scheme="library/{module}.html"),
)


def _lookup(package: str | None, name: str) -> tuple[object, object | None]:
    """The object called ``name`` in the installed package, and the class it is a member of."""
    parts = name.split(".")
    if package is not None and parts[0] != package:
        raise ValueError(f"{name!r} is not a name of package {package!r}")
    for split in range(len(parts), 0, -1):  # the longest importable module prefix
        try:
            obj = importlib.import_module(".".join(parts[:split]))
        except ImportError:
            continue
        owner = None
        for attr in parts[split:]:
            owner, obj = obj, getattr(obj, attr)  # AttributeError: the name does not exist
        return obj, owner if inspect.isclass(owner) else None
    raise ImportError(name)


def _role(obj, owner) -> str:
    if inspect.ismodule(obj):
        return "module"
    if inspect.isclass(obj):
        return "class"
    if callable(obj):
        return "method" if owner is not None else "function"
    return "attribute" if owner is not None else "data"


def _defining_path(obj) -> str | None:
    module, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    if not (isinstance(module, str) and isinstance(qualname, str)) or "<" in qualname:
        return None
    path = f"{module}.{qualname}"
    return None if any(part.startswith("_") for part in path.split(".")) else path


def inventory_entries(library: Library) -> list[tuple[str, str, str]]:
    """``(name, role, page)`` of every linked name and of its public defining path, sorted."""
    entries = {}
    for name in library.names:
        obj, owner = _lookup(library.package, name)
        role, page = _role(obj, owner), library.page(name)
        entries[name] = (role, page)
        other = _defining_path(obj)  # in the same package (not ``posix.replace`` for ``os.replace``)
        if other is not None and other != name and other.partition(".")[0] == name.partition(".")[0]:
            entries.setdefault(other, (role, page))
    return sorted((name, role, page) for name, (role, page) in entries.items())


def inventory_bytes(library: Library) -> bytes:
    """The Sphinx inventory (version 2) of the library: header, then zlib-compressed entries."""
    if library.package is None:
        version = platform.python_version()
    else:
        version = str(getattr(importlib.import_module(library.package), "__version__", ""))
    header = (f"# Sphinx inventory version 2\n# Project: {library.project}\n# Version: {version}\n"
              "# The remainder of this file is compressed using zlib.\n")
    lines = "".join(f"{name} py:{role} 1 {page} -\n" for name, role, page in inventory_entries(library))
    return header.encode() + zlib.compress(lines.encode(), 9)


def intersphinx_mapping() -> dict[str, tuple[str, str]]:
    """The ``intersphinx_mapping`` of ``conf.py``: each library's site and its local inventory."""
    return {lib.key: (lib.url, (INVENTORY_DIR / f"{lib.key}.inv").as_posix()) for lib in LIBRARIES}


def write_inventories(app, config) -> None:
    from sphinx.util import logging

    srcdir = Path(app.srcdir)
    for library in LIBRARIES:
        path = library.inventory_path(srcdir)
        data = inventory_bytes(library)
        path.parent.mkdir(parents=True, exist_ok=True)
        if not path.exists() or path.read_bytes() != data:
            path.write_bytes(data)
    logging.getLogger(__name__).info(
        f"saddlectl_intersphinx: {len(LIBRARIES)} local inventories in {INVENTORY_DIR}")


def alias_reference(app, env, node, contnode):
    """Resolve ``np.ndarray`` (a string annotation with a module alias) as ``numpy.ndarray``."""
    from sphinx.ext.intersphinx import missing_reference as intersphinx_reference

    if node.get("refdomain") != "py":
        return None
    head, _, rest = node["reftarget"].partition(".")
    package = next((lib.package for lib in LIBRARIES if lib.alias == head), None)
    if package is None or not rest:
        return None
    full = node.deepcopy()
    full["reftarget"] = f"{package}.{rest}"
    return intersphinx_reference(app, env, full, contnode)


def setup(app):
    app.setup_extension("sphinx.ext.intersphinx")
    app.connect("config-inited", write_inventories)  # before builder-inited reads them
    app.connect("missing-reference", alias_reference, priority=600)  # after intersphinx
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
