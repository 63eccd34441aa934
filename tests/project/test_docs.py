"""The README and the CLI docstring describe the code that exists (no drift)."""

import ast
import importlib
import re
import sys
import tomllib
import zlib

import pytest
import yaml
from testkit import ROOT

import saddlectl
from saddlectl import cli
from saddlectl.studies.registry import kinds

README = (ROOT / "README.md").read_text(encoding="utf-8")


def test_readme_lists_every_study_kind():
    block = README[README.index("## Study files"):]
    for name in kinds():
        assert re.search(rf"\b{name}\b", block), f"README's study-file section lacks kind {name!r}"


def test_cli_docstring_names_every_subcommand():
    sub = next(a for a in cli.build_parser()._actions if a.dest == "command")
    first_line = cli.__doc__.splitlines()[0]
    for name in sub.choices:
        assert name in first_line, f"cli docstring does not name {name!r}"


def test_readme_layout_names_every_subpackage():
    layout = README[README.index("## Layout"):]
    for pkg in sorted(p.parent.name for p in (ROOT / "saddlectl").glob("*/__init__.py")):
        assert f"`saddlectl/{pkg}`" in layout, f"README's layout table lacks saddlectl/{pkg}"


# ---------------------------------------------------------------- documentation infrastructure
DOCS = ROOT / "docs"
TYPOGRAPHIC_QUOTES = "\u2018\u2019\u201c\u201d"  # ‘ ’ “ ”
_RST_BLOCK_START = re.compile(r"^\s*(\.\. (code-block|code|sourcecode)::.*|.*::)\s*$")


def _conf_assignments() -> dict[str, ast.expr]:
    tree = ast.parse((DOCS / "conf.py").read_text(encoding="utf-8"))
    return {t.id: node.value for node in tree.body if isinstance(node, ast.Assign)
            for t in node.targets if isinstance(t, ast.Name)}


def _intersphinx_module():
    sys.path.insert(0, str(DOCS / "_ext"))
    try:
        return importlib.import_module("saddlectl_intersphinx")
    finally:
        sys.path.remove(str(DOCS / "_ext"))


def rst_code(text: str) -> list[str]:
    """Inline literals and literal blocks (after ``::`` or a code-block directive) of reST text."""
    found = re.findall(r"``(.+?)``", text, re.S)
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        if _RST_BLOCK_START.match(lines[i]):
            indent = len(lines[i]) - len(lines[i].lstrip())
            j = i + 1
            while j < len(lines) and (not lines[j].strip()
                                      or len(lines[j]) - len(lines[j].lstrip()) > indent):
                j += 1
            found.append("\n".join(lines[i + 1:j]))
            i = j
        else:
            i += 1
    return found


def md_code(text: str) -> list[str]:
    """Fenced blocks and inline code of Markdown text."""
    fences = re.findall(r"^```[^\n]*\n(.*?)^```", text, re.S | re.M)
    inline = re.findall(r"`([^`\n]+)`", re.sub(r"^```.*?^```", "", text, flags=re.S | re.M))
    return fences + inline


def cli_help_texts() -> list[str]:
    import argparse

    texts = []

    def walk(parser):
        texts.extend(t for t in (parser.description, parser.epilog) if t)
        for action in parser._actions:
            if action.help not in (None, argparse.SUPPRESS):
                texts.append(action.help)
            if isinstance(action, argparse._SubParsersAction):
                texts.extend(c.help for c in action._choices_actions if c.help)
                for sub in action.choices.values():
                    walk(sub)

    walk(cli.build_parser())
    return texts


def test_code_extractors_find_a_typographic_quote():
    # the scanner below must see commands in every form the sources write them
    rst = "Run ``saddlectl info --set a=\u20181\u2019`` or::\n\n   saddlectl run \u201cx\u201d\n\nDone.\n"
    assert [c for c in rst_code(rst) if any(q in c for q in TYPOGRAPHIC_QUOTES)] == [
        "saddlectl info --set a=\u20181\u2019", "\n   saddlectl run \u201cx\u201d\n"]
    directive = ".. code-block:: bash\n\n   saddlectl run \u2018x\u2019\n"
    assert any("\u2018" in c for c in rst_code(directive))
    md = "Use `--set a=\u20181\u2019`.\n\n```bash\nsaddlectl run \u201cx\u201d\n```\n"
    assert sorted(c for c in md_code(md) if any(q in c for q in TYPOGRAPHIC_QUOTES)) == [
        "--set a=\u20181\u2019", "saddlectl run \u201cx\u201d\n"]
    assert rst_code("Prose \u201cquoted\u201d here.\n") == []


def test_no_typographic_quotes_in_commands_or_code():
    sources = [*DOCS.rglob("*.rst"), *DOCS.glob("*.md"), *DOCS.glob("*/*.md"), ROOT / "README.md",
               ROOT / "CHANGELOG.md", *(ROOT / "examples").glob("*.py"), *(ROOT / "saddlectl").rglob("*.py")]
    bad = []
    for path in sources:
        if {"_generated", "auto_examples", "_build"} & set(path.relative_to(ROOT).parts):
            continue
        text = path.read_text(encoding="utf-8")
        blocks = md_code(text) if path.suffix == ".md" else rst_code(text)
        bad += [f"{path.relative_to(ROOT)}: {b.strip()[:80]!r}" for b in blocks
                if any(q in b for q in TYPOGRAPHIC_QUOTES)]
    # the CLI's help texts are shown as they are (saddlectl --help) and rendered on the CLI page
    bad += [f"CLI help: {t[:80]!r}" for t in cli_help_texts() if any(q in t for q in TYPOGRAPHIC_QUOTES)]
    assert not bad, "typographic quotes in code or commands:\n" + "\n".join(bad)


def test_docs_conf_turns_smart_quotes_off():
    # docutils would render '100 nm' in prose and help texts with typographic quotes
    value = _conf_assignments()["smartquotes"]
    assert isinstance(value, ast.Constant) and value.value is False


def test_mathjax_is_served_with_the_site():
    conf = _conf_assignments()
    path = conf["mathjax_path"]
    assert isinstance(path, ast.Constant) and "://" not in path.value and not path.value.startswith("//")
    assert path.value.endswith(".js")
    extensions = [e.value for e in conf["extensions"].elts]
    assert "sphinx-mathjax-offline" in extensions  # copies MathJax into _static/ of the site
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    docs_extra = extras["docs"]
    assert any(d.startswith("sphinx-mathjax-offline") for d in docs_extra)


def test_intersphinx_maps_the_six_libraries_to_local_inventories():
    module = _intersphinx_module()
    conf = _conf_assignments()
    assert ast.unparse(conf["intersphinx_mapping"]) == "local_inventories()"
    assert "saddlectl_intersphinx" in [e.value for e in conf["extensions"].elts]
    mapping = module.intersphinx_mapping()
    assert set(mapping) >= {"numpy", "scipy", "xarray", "matplotlib", "control", "casadi"}
    for key, (url, location) in mapping.items():
        assert url.startswith("https://") and url.endswith("/"), key
        assert "://" not in location and location.endswith(f"{key}.inv"), key  # nothing downloaded


def _read_inventory(data: bytes) -> list[list[str]]:
    header, _, body = data.partition(b"# The remainder of this file is compressed using zlib.\n")
    assert header.startswith(b"# Sphinx inventory version 2\n")
    return [line.split(" ", 4) for line in zlib.decompress(body).decode().splitlines()]


def test_local_inventories_hold_every_listed_name_with_its_page():
    module = _intersphinx_module()
    for library in module.LIBRARIES:
        data = module.inventory_bytes(library)
        assert data == module.inventory_bytes(library)  # deterministic
        entries = {name: (role, uri) for name, role, _, uri, _ in _read_inventory(data)}
        for name in library.names:
            role, uri = entries[name]
            assert role in {"py:class", "py:function", "py:method", "py:module", "py:data"}, (name, role)
            assert name.rpartition(".")[2] in uri, (name, uri)  # its page or its anchor names it
            assert "://" not in uri  # relative to the library's site
    # the defining path autodoc writes in signatures links to the same page
    xarray_lib = next(lib for lib in module.LIBRARIES if lib.key == "xarray")
    entries = {n: uri for n, _, _, uri, _ in _read_inventory(module.inventory_bytes(xarray_lib))}
    assert entries["xarray.core.dataset.Dataset"] == entries["xarray.Dataset"]


def test_an_unknown_name_fails_the_inventory():
    module = _intersphinx_module()
    bogus = module.Library("numpy", "NumPy", "numpy", "https://numpy.org/doc/stable/",
                           names=("numpy.no_such_function",))
    with pytest.raises(AttributeError):
        module.inventory_entries(bogus)


def test_citation_file_cites_the_paper_by_its_arxiv_id():
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software" and cff["title"] == "saddlectl"
    assert cff["version"] == saddlectl.__version__ and cff["license"] == "MIT"
    assert cff["authors"] and all("name" in a or "family-names" in a for a in cff["authors"])
    paper = cff["preferred-citation"]
    assert paper["title"] == "All-optical Saddle Trap"
    assert {a["family-names"] for a in paper["authors"]} >= {"Tandeitnik", "Guerreiro"}
    assert "arXiv:2407.12668" in [i["value"] for i in paper["identifiers"]]
    assert paper["url"] == "https://arxiv.org/abs/2407.12668"


def test_readme_cites_the_paper_inside_the_repository():
    assert "../shared" not in README and "arXiv:2407.12668" in README
    for path in [*DOCS.rglob("*.rst"), *DOCS.rglob("*.md")]:
        assert "../shared" not in path.read_text(encoding="utf-8"), path


def test_changelog_and_citation_are_linked_from_the_docs():
    changelog = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert "## Unreleased" in changelog
    assert "../CHANGELOG.md" in (DOCS / "changelog.md").read_text(encoding="utf-8")
    index = (DOCS / "index.rst").read_text(encoding="utf-8")
    assert re.search(r"^   changelog$", index, re.M) and "CITATION.cff" in index and "2407.12668" in index
