"""The README and the CLI docstring describe the code that exists (no drift)."""

import re

from saddlectl import cli
from saddlectl.studies.registry import kinds
from tests.conftest import ROOT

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
