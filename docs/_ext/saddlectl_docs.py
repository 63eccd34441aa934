"""Sphinx extension of the saddlectl site: pages generated from the code at build time.

* ``_generated/api/``: one page per module of ``saddlectl`` (the study kinds' modules excepted:
  they are reached through the registry, see below) with autosummary tables of its public names,
  which autosummary turns into one stub page per name (``_generated/api/stubs/``);
* ``_generated/study_kinds.rst``: every registered study kind with the fields of its
  ``params_model`` (type, default, constraints, description), nested models included, and
  ``_generated/setup_schema.rst``: the same for the sections of a setup file;
* a check that every public name has a docstring (a warning, so ``-W`` fails the build).

Public names (decided from the packages):

* a package whose ``__init__`` defines ``__all__`` (``saddlectl``, ``control``, ``io``, ``linalg``,
  ``protocols``, ``quantum``, ``simulator``, ``stability``) exports its curated API: those names are
  documented under the package's path (``saddlectl.control.periodic_care``);
* every other module's public names are its ``__all__`` if it defines one, else the functions and
  classes it defines whose names do not start with an underscore; a name that a package above
  already documents is listed on the module page with a link, not documented twice;
* public methods and properties defined in a documented class are public names too (checked for a
  docstring; rendered on the class page by ``autoclass :members:``).

Everything is written only when its text changed, so an unchanged build stays incremental.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path

from sphinx.pycode import ModuleAnalyzer
from sphinx.util import logging

logger = logging.getLogger(__name__)

ROOT_PACKAGE = "saddlectl"
#: modules left out of the API reference: study kinds are plug-ins of the registry, documented
#: on the study-kind reference page from their parameter models
EXCLUDED_PREFIXES = ("saddlectl.studies.kinds",)


# ----------------------------------------------------------------------------------- inventory
@dataclass
class Entry:
    """One public name at its documented path."""

    name: str
    module: str  # the module or package it is documented under
    obj: object
    kind: str  # "class", "function", "data"
    doc_module: str | None = None  # data: the module whose source holds its ``#:`` comment

    @property
    def path(self) -> str:
        return f"{self.module}.{self.name}"


@dataclass
class ModuleInfo:
    name: str
    module: types.ModuleType
    is_package: bool
    entries: list[Entry] = field(default_factory=list)
    elsewhere: list[tuple[str, str]] = field(default_factory=list)  # (name, documented path)


def _kind(obj) -> str | None:
    if inspect.isclass(obj):
        return "class"
    if inspect.isfunction(obj) or inspect.isbuiltin(obj) or _is_wrapped_function(obj):
        return "function"
    if inspect.ismodule(obj):
        return None
    return "data"


def module_names() -> list[str]:
    package = importlib.import_module(ROOT_PACKAGE)
    names = [ROOT_PACKAGE] + [m.name for m in pkgutil.walk_packages(package.__path__, ROOT_PACKAGE + ".")]
    return [n for n in names if not n.startswith(EXCLUDED_PREFIXES)]


def declared_names(module: types.ModuleType) -> list[str]:
    """``__all__``, or the public functions and classes the module defines."""
    if hasattr(module, "__all__"):
        return list(module.__all__)
    return [n for n, o in vars(module).items()
            if not n.startswith("_") and getattr(o, "__module__", None) == module.__name__
            and (inspect.isfunction(o) or inspect.isclass(o) or _is_wrapped_function(o))]


def _is_wrapped_function(obj) -> bool:
    """A function behind ``functools.cache`` / ``lru_cache`` / ``wraps``."""
    return callable(obj) and inspect.isfunction(inspect.unwrap(obj)) and not inspect.isclass(obj)


def _assigns(module_name: str, name: str) -> bool:
    try:
        source = inspect.getsource(importlib.import_module(module_name))
    except (OSError, TypeError):
        return False
    return re.search(rf"^{re.escape(name)}\s*(:[^=\n]*)?=", source, re.M) is not None


def inventory() -> dict[str, ModuleInfo]:
    """Every documented module with its entries (each public object documented once)."""
    infos: dict[str, ModuleInfo] = {}
    for name in module_names():
        module = importlib.import_module(name)
        infos[name] = ModuleInfo(name, module, hasattr(module, "__path__"))
    documented: dict[tuple[str, int], str] = {}  # (name, id) -> path

    def key(n, o):
        return (n, id(o))

    # 1. curated package exports, top-down (the shortest path wins)
    for name in sorted((n for n, i in infos.items() if i.is_package and hasattr(i.module, "__all__")),
                       key=lambda n: n.count(".")):
        info = infos[name]
        where = getattr(info.module, "_WHERE", {})
        for public in info.module.__all__:
            obj = getattr(info.module, public)
            if inspect.ismodule(obj) and public in where:
                # a lazy export shadowed by a submodule of the same name (importing ``pkg.name``
                # sets ``pkg.name`` to the module): ``from pkg import name`` breaks; a build error
                logger.warning(f"saddlectl_docs: {name}.{public} is shadowed by the submodule of the "
                               "same name once that is imported; rename the module")
                continue
            kind = _kind(obj)
            if kind is None or key(public, obj) in documented:
                if kind is not None:
                    info.elsewhere.append((public, documented[key(public, obj)]))
                continue
            entry = Entry(public, name, obj, kind)
            info.entries.append(entry)
            documented[key(public, obj)] = entry.path
    # 2. the modules' own public names: where they are defined first, then re-exporting modules
    plain = [n for n, i in infos.items() if not (i.is_package and hasattr(i.module, "__all__"))]

    def defined_here(mod_name, public, obj):
        if inspect.isclass(obj) or inspect.isfunction(obj) or _is_wrapped_function(obj):
            return getattr(obj, "__module__", None) == mod_name
        return _assigns(mod_name, public)

    for first_pass in (True, False):
        for name in plain:
            info = infos[name]
            for public in declared_names(info.module):
                obj = getattr(info.module, public)
                kind = _kind(obj)
                if kind is None or defined_here(name, public, obj) is not first_pass:
                    continue
                if key(public, obj) in documented:
                    if documented[key(public, obj)] != f"{name}.{public}":
                        info.elsewhere.append((public, documented[key(public, obj)]))
                    continue
                entry = Entry(public, name, obj, kind)
                info.entries.append(entry)
                documented[key(public, obj)] = entry.path
    # the source of every data entry's ``#:`` comment
    for info in infos.values():
        for entry in info.entries:
            if entry.kind == "data":
                entry.doc_module = _defining_module(entry, infos)
    return infos


def _defining_module(entry: Entry, infos: dict[str, ModuleInfo]) -> str | None:
    where = getattr(infos[entry.module].module, "_WHERE", {})  # lazy packages name the module
    if entry.name in where:
        return where[entry.name]
    if _assigns(entry.module, entry.name):
        return entry.module
    for name, info in infos.items():
        if vars(info.module).get(entry.name) is entry.obj and _assigns(name, entry.name):
            return name
    return None


def data_comment(entry: Entry) -> list[str]:
    if entry.doc_module is None:
        return []
    try:
        docs = ModuleAnalyzer.for_module(entry.doc_module).find_attr_docs()
    except Exception:  # a module without source: no comment
        return []
    lines = list(docs.get(("", entry.name), []))
    return lines if any(line.strip() for line in lines) else []


# ----------------------------------------------------------------------------- docstring check
def own_doc(obj) -> str | None:
    doc = obj.__dict__.get("__doc__") if inspect.isclass(obj) else getattr(obj, "__doc__", None)
    return doc if doc and doc.strip() else None


def class_members(cls) -> list[tuple[str, object]]:
    """Public methods and properties defined in ``cls`` itself."""
    out = []
    for attr, member in vars(cls).items():
        if attr.startswith("_"):
            continue
        if isinstance(member, property):
            out.append((attr, member.fget))
        elif isinstance(member, staticmethod | classmethod):
            out.append((attr, member.__func__))
        elif inspect.isfunction(member):
            out.append((attr, member))
    return out


def missing_docstrings(infos: dict[str, ModuleInfo]) -> list[str]:
    missing = []
    for info in infos.values():
        if not (info.module.__doc__ or "").strip():
            missing.append(f"module {info.name}")
        for entry in info.entries:
            if entry.kind == "data":
                if not data_comment(entry):
                    missing.append(f"{entry.path} (a constant: give it a '#:' comment in "
                                   f"{entry.doc_module or 'its module'})")
                continue
            if own_doc(entry.obj) is None:
                missing.append(entry.path)
            if entry.kind == "class":  # an override may take its docstring from the base class
                for attr, member in class_members(entry.obj):
                    if member is not None and not (inspect.getdoc(getattr(entry.obj, attr)) or "").strip():
                        missing.append(f"{entry.path}.{attr}")
    return missing


# ------------------------------------------------------------------------------- API pages
def _heading(text: str, char: str = "=") -> str:
    return f"{text}\n{char * len(text)}\n"


def _value(obj) -> str:
    text = repr(obj)
    return text if len(text) <= 120 else text[:117] + "..."


def module_page(info: ModuleInfo, infos: dict[str, ModuleInfo]) -> str:
    lines = [_heading(info.name), f".. automodule:: {info.name}", ""]
    parent = info.name.rpartition(".")[0]
    clash = parent in infos and any(e.path == info.name for e in infos[parent].entries)
    if clash:  # the package exports a function of the same name: that one owns the target
        lines[-1:] = ["   :no-index:", ""]
    lines += [f".. currentmodule:: {info.name}", ""]
    groups = (("Classes", "class"), ("Functions", "function"))
    for title, kind in groups:
        names = [e.name for e in info.entries if e.kind == kind]
        if names:
            lines += [".. rubric:: " + title, "", ".. autosummary::", "   :toctree: stubs",
                      "   :nosignatures:", "", *[f"   {n}" for n in names], ""]
    data = [e for e in info.entries if e.kind == "data"]
    if data:
        lines += [".. rubric:: Constants", ""]
        for entry in data:
            lines += [f".. py:data:: {entry.name}", f"   :value: {_value(entry.obj)}", ""]
            lines += [f"   {line}" if line else "" for line in data_comment(entry)] + [""]
    if info.elsewhere:
        links = ", ".join(f":obj:`{name} <{path}>`" for name, path in sorted(info.elsewhere))
        lines += [".. rubric:: Documented elsewhere", "",
                  f"Also public here, documented at the path users import them from: {links}.", ""]
    children = sorted(n for n in infos if n.rpartition(".")[0] == info.name)
    if children:
        lines += [".. rubric:: Modules", "", ".. toctree::", "   :maxdepth: 1", "",
                  *[f"   {n}" for n in children], ""]
    return "\n".join(lines)


def api_pages(infos: dict[str, ModuleInfo]) -> dict[str, str]:
    return {f"{name}.rst": module_page(info, infos) for name, info in infos.items()}


# ------------------------------------------------------------------------- study-kind reference
def _type_text(annotation) -> str:
    if annotation is type(None):
        return "None"
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        return _type_text(typing.get_args(annotation)[0])
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(annotation))
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_text(a) for a in typing.get_args(annotation))
    if origin is not None:
        args = ", ".join("..." if a is Ellipsis else _type_text(a) for a in typing.get_args(annotation))
        return f"{getattr(origin, '__name__', str(origin))}[{args}]"
    if isinstance(annotation, type):
        return annotation.__name__
    return str(annotation).replace("typing.", "")


def _constraints(info) -> str:
    out = []
    symbols = {"gt": ">", "ge": ">=", "lt": "<", "le": "<=", "min_length": "min length",
               "max_length": "max length", "pattern": "pattern"}
    for meta in info.metadata:
        for attr, symbol in symbols.items():
            value = getattr(meta, attr, None)
            if value is not None:
                out.append(f"{symbol} {value!r}" if attr == "pattern" else f"{symbol} {value}")
    args = typing.get_args(info.annotation)
    for arg in args:  # tuple[Annotated[float, Gt(0)], ...]: constraints of the items
        for meta in typing.get_args(arg)[1:] if typing.get_origin(arg) is typing.Annotated else ():
            for attr, symbol in symbols.items():
                value = getattr(meta, attr, None)
                if value is not None:
                    out.append(f"each {symbol} {value}")
    return ", ".join(out)


def _default_text(info) -> str:
    from pydantic import BaseModel
    from pydantic_core import PydanticUndefined

    if info.is_required():
        return "required"
    value = info.default_factory() if info.default_factory is not None else info.default
    if value is PydanticUndefined:
        return "required"
    if isinstance(value, BaseModel):
        return "see below"
    return f"``{_value(value)}``"


def _nested_models(annotation) -> list:
    from pydantic import BaseModel

    found = []
    stack = [annotation]
    while stack:
        a = stack.pop()
        if isinstance(a, type) and issubclass(a, BaseModel):
            found.append(a)
        else:
            stack.extend(typing.get_args(a))
    return found


def _escape(text: str) -> str:
    return text.replace("\\", "\\\\").replace("*", "\\*").replace("|", "\\|").replace("`", "\\`")


def _model_table(model, title: str) -> tuple[list[str], list]:
    lines = [f".. list-table:: ``{title}``", "   :header-rows: 1", "   :widths: 22 22 16 40", "",
             "   * - key", "     - type", "     - default", "     - description"]
    nested = []
    for name, info in model.model_fields.items():
        description = _escape(info.description or "")
        constraints = _constraints(info)
        if constraints:
            description = f"{description} ({_escape(constraints)})" if description else _escape(constraints)
        lines += [f"   * - ``{name}``", f"     - {_escape(_type_text(info.annotation))}",
                  f"     - {_default_text(info)}", f"     - {description}"]
        for sub in _nested_models(info.annotation):
            nested.append((f"{title}.{name}", sub))
    return [*lines, ""], nested


def study_kinds_page() -> str:
    from saddlectl.studies.registry import kinds

    lines = []
    described: dict[str, str] = {}  # module -> the first kind whose page shows its docstring
    for name, kind in sorted(kinds().items()):
        lines += [f".. _kind-{name}:", "", _heading(name, "-"), _escape(kind.description) + ".", ""]
        module = inspect.getmodule(kind.compute)
        doc = inspect.getdoc(module) if module else ""
        if kind.params_model.__doc__:
            lines += [f"Parameter model: ``{kind.params_model.__name__}`` "
                      f"(``{kind.params_model.__module__}``), {_escape(inspect.getdoc(kind.params_model))}",
                      ""]
        lines += [f"Needs a saddle: {'yes' if kind.needs_saddle else 'no'}. "
                  f"Module: ``{module.__name__ if module else '?'}``.", ""]
        if module is not None and module.__name__ in described:
            lines += [f"The module is described under :ref:`kind-{described[module.__name__]}`.", ""]
        elif doc:
            described[module.__name__] = name
            lines += [*escape_bars(doc.splitlines()), ""]
        queue = [("params", kind.params_model)]
        seen = set()
        while queue:
            title, model = queue.pop(0)
            if (title, model) in seen:
                continue
            seen.add((title, model))
            table, nested = _model_table(model, title)
            lines += table
            queue += nested
    return "\n".join(lines)


# ------------------------------------------------------------------ plain-text formulas in rst
_INLINE_LITERAL = re.compile(r"(``.+?``)")


def _literal(part: str) -> str:
    # autosummary ends a summary at the first "." followed by whitespace: inside a literal
    # (``A[K-1] @ ... @ A[0]``) a zero-width space after the period keeps the sentence whole
    return part.replace(". ", ".\u200b ")


def escape_bars(lines: list[str]) -> list[str]:
    """Escape ``|`` outside inline literals and literal blocks (and keep literals whole for autosummary).

    The docstrings write formulas in plain text, with ``|x|`` for an absolute value or a norm; reST
    would read ``|x|`` as a substitution reference (there are no substitutions, tables or line
    blocks in the docstrings). Literal blocks (after a line ending in ``::``) are left alone.
    """
    out, block_indent, pending, pending_indent = [], None, False, 0
    for line in lines:
        stripped = line.strip()
        indent = len(line) - len(line.lstrip())
        if block_indent is not None and stripped and indent <= block_indent:
            block_indent = None
        if pending and stripped:
            block_indent, pending = (indent - 1, False) if indent > pending_indent else (None, False)
        if block_indent is None and ("|" in line or "``" in line):
            line = "".join(_literal(part) if part.startswith("``") and part.endswith("``") and len(part) >= 4
                           else part.replace("|", "\\|") for part in _INLINE_LITERAL.split(line))
        if block_indent is None and stripped.endswith("::"):
            pending, pending_indent = True, indent
        out.append(line)
    return out


def process_docstring(app, what, name, obj, options, lines) -> None:
    lines[:] = escape_bars(lines)


def cli_parser():
    """The CLI's argument parser with its help texts escaped for reST (``*`` and ``|``), for
    sphinx-argparse: the parser itself prints them as they are."""
    import argparse

    from saddlectl.cli import build_parser

    def escape(text):
        return None if text is None else text.replace("*", "\\*").replace("|", "\\|")

    def walk(parser):  # help texts are parsed as reST, descriptions are shown as they are
        for action in parser._actions:
            if action.help not in (None, argparse.SUPPRESS):
                action.help = escape(action.help)
            if isinstance(action, argparse._SubParsersAction):
                for choice in action._choices_actions:
                    choice.help = escape(choice.help)
                for sub in action.choices.values():
                    walk(sub)

    parser = build_parser()
    walk(parser)
    return parser


def setup_schema_page() -> str:
    """Every section of a setup file (:class:`saddlectl.config.schema.Setup`), nested models included."""
    from saddlectl.config.schema import Setup

    lines, queue, seen = [], [("setup", Setup)], set()
    while queue:
        title, model = queue.pop(0)
        if model in seen:
            continue
        seen.add(model)
        doc = inspect.getdoc(model) or ""
        lines += [f"**{title}** (``{model.__name__}``): {_escape(doc.split(chr(10) * 2)[0])}", ""]
        table, nested = _model_table(model, title)
        lines += table
        queue += [(t.replace("setup.", "", 1), m) for t, m in nested]
    return "\n".join(lines)


# ------------------------------------------------------------------------- cross-references
#: every other name of a documented object -> the path it is documented at
ALIASES: dict[str, str] = {}
#: last component of a documented path -> the documented paths that end with it
SHORT: dict[str, set[str]] = {}


def build_aliases(infos: dict[str, ModuleInfo]) -> None:
    """Each object is documented once (at the path users import it from); docstrings name it by
    its defining module (``saddlectl.control.lqg.energy_weights``) or by a short name within a
    module (``:func:`design_lti_lqg```): both resolve through these tables."""
    ALIASES.clear()
    SHORT.clear()
    for info in infos.values():
        for entry in info.entries:
            ALIASES[entry.path] = entry.path
            qualname = getattr(entry.obj, "__qualname__", None)
            module = getattr(entry.obj, "__module__", None) if entry.kind != "data" else entry.doc_module
            if entry.kind == "data" and module:
                ALIASES.setdefault(f"{module}.{entry.name}", entry.path)
            elif module and qualname and "<" not in qualname:
                ALIASES.setdefault(f"{module}.{qualname}", entry.path)
            SHORT.setdefault(entry.name, set()).add(entry.path)
        for name, path in info.elsewhere:
            ALIASES.setdefault(f"{info.name}.{name}", path)
    documented = {id(e.obj): e.path for i in infos.values() for e in i.entries if e.kind != "data"}
    for info in infos.values():  # a module that imports a documented function or class
        for name, obj in vars(info.module).items():
            if not name.startswith("_") and id(obj) in documented:
                ALIASES.setdefault(f"{info.name}.{name}", documented[id(obj)])


def _resolve_alias(target: str) -> str | None:
    if target in ALIASES:
        return ALIASES[target]
    head, _, tail = target.rpartition(".")  # a member of a documented class
    while head:
        if head in ALIASES:
            return f"{ALIASES[head]}.{tail}" if tail else ALIASES[head]
        head, _, last = head.rpartition(".")
        tail = f"{last}.{tail}"
    return None


def missing_reference(app, env, node, contnode):
    """Resolve a Python reference by the other names of the documented object (see ALIASES)."""
    if node.get("refdomain") != "py":
        return None
    target = node["reftarget"]
    module, cls = node.get("py:module"), node.get("py:class")
    candidates = [target]
    if module:
        parts = module.split(".")
        candidates += [".".join([*parts[:i], target]) for i in range(len(parts), 0, -1)]
        if cls:
            candidates.insert(1, f"{module}.{cls}.{target}")
    domain = env.domains["py"]
    for candidate in candidates:
        resolved = _resolve_alias(candidate)
        if resolved is not None and resolved != target:
            ref = domain.resolve_xref(env, node["refdoc"], app.builder, "obj", resolved, node, contnode)
            if ref is not None:
                return ref
    short = SHORT.get(target.rpartition(".")[2], set()) if "." not in target else set()
    if len(short) == 1:  # a short name that only one documented object has
        return domain.resolve_xref(env, node["refdoc"], app.builder, "obj", next(iter(short)), node,
                                   contnode)
    return None


# --------------------------------------------------------------------------------- the hooks
def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


def generate(app, config) -> None:
    out = Path(app.srcdir) / "_generated"
    infos = inventory()
    pages = api_pages(infos)
    for name, text in pages.items():
        _write(out / "api" / name, text)
    for stale in (out / "api").glob("*.rst"):  # a module that was removed or renamed
        if stale.name not in pages:
            stale.unlink()
    build_aliases(infos)
    _write(out / "study_kinds.rst", study_kinds_page())
    _write(out / "setup_schema.rst", setup_schema_page())
    n_entries = sum(len(i.entries) for i in infos.values())
    n_members = sum(len(class_members(e.obj)) for i in infos.values() for e in i.entries
                    if e.kind == "class")
    logger.info(f"saddlectl_docs: {len(infos)} module pages, {n_entries} public names "
                f"({n_members} public methods/properties)")
    # numpydoc's GL08 ("no docstring") sees an object's own __doc__ only: leave out what is
    # documented otherwise -- a method or property override whose docstring autodoc takes from
    # the base class, and class attributes documented by a ``#:`` comment
    exclude = set(config.numpydoc_validation_exclude)
    for info in infos.values():
        for entry in info.entries:
            if entry.kind != "class":
                continue
            for attr, member in class_members(entry.obj):
                if member is not None and own_doc(member) is None:
                    exclude.add(f"^{re.escape(entry.path + '.' + attr)}$")
            for attr, value in vars(entry.obj).items():
                if not attr.startswith("_") and not callable(value) and not isinstance(
                        value, property | staticmethod | classmethod):
                    exclude.add(f"^{re.escape(entry.path + '.' + attr)}$")
    config.numpydoc_validation_exclude = exclude
    for name in missing_docstrings(infos):
        logger.warning(f"public name without a docstring: {name}", type="saddlectl", subtype="docstring")


def setup(app):
    app.connect("config-inited", generate, priority=400)  # before numpydoc reads its exclusions
    app.connect("autodoc-process-docstring", process_docstring, priority=600)  # after numpydoc
    app.connect("missing-reference", missing_reference)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
