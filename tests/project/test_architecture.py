"""Structure rules of the package (docs/architecture.md): layers, private names, module sizes."""

import ast

import pytest
from testkit import ROOT

PACKAGE = ROOT / "saddlectl"
MODULES = sorted(PACKAGE.rglob("*.py"))
MAX_LINES = 800


def _imports(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("saddlectl"):
            yield node.module, [alias.name for alias in node.names]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("saddlectl"):
                    yield alias.name, []


def _module_name(path):
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_module_imports_another_modules_private_names(path):
    own = _module_name(path)
    for module, names in _imports(path):
        if module == own:
            continue
        private_module = [p for p in module.split(".") if p.startswith("_") and p != "__init__"]
        assert not private_module, f"{own} imports the private module {module}"
        private = [n for n in names if n.startswith("_")]
        assert not private, f"{own} imports private names {private} from {module}"


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_modules_are_small(path):
    n = len(path.read_text(encoding="utf-8").splitlines())
    assert n <= MAX_LINES, f"{path.relative_to(ROOT)} has {n} lines (at most {MAX_LINES})"


def _layer_table():
    """The layer table of docs/architecture.md (the fenced block after "## Layers"), bottom first.

    Each line is ``<layer> <unit> [<unit> ...]``; a unit is a sub-package or a top-level module of
    ``saddlectl``. Units joined by ``<`` are ordered inside their layer (each may import those before it).
    Returns ``{unit: (layer index, order inside the layer or None)}``.
    """
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    block = text.split("## Layers", 1)[1].split("```", 2)[1]
    table = {}
    for index, line in enumerate(row for row in block.splitlines() if row.strip()):
        _, *units = line.split()
        ordered = "<" in units
        for position, unit in enumerate(u for u in units if u != "<"):
            table[unit] = (index, position if ordered else None)
    return table


LAYERS = _layer_table()


def _unit(module):
    """The table's unit of a dotted module name (``saddlectl.control.lqg`` -> ``control``)."""
    parts = module.split(".")
    return "__init__" if len(parts) == 1 else parts[1]


def test_every_package_and_module_has_a_layer():
    units = {_unit(_module_name(path)) for path in MODULES}
    missing, absent = sorted(units - set(LAYERS)), sorted(set(LAYERS) - units)
    assert not missing and not absent, (f"units missing from the table of docs/architecture.md: {missing}; "
                                        f"listed but absent: {absent}")


def _may_import(importer, imported):
    (layer, order), (other_layer, other_order) = LAYERS[importer], LAYERS[imported]
    if importer == imported or other_layer < layer:
        return True
    return other_layer == layer and (order is None or other_order < order)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_layers_point_one_way(path):
    own = _module_name(path)
    for module, _ in _imports(path):
        if module == "saddlectl":
            continue  # the package face (lazy names) is not a layer to import from
        assert _may_import(_unit(own), _unit(module)), (
            f"{own} imports {module}: {_unit(own)} may not import {_unit(module)} "
            "(docs/architecture.md, Layers)")


def test_only_verification_studies_and_the_interface_import_the_simulator():
    """The rule the layer table implies, stated on its own: designs and analyses never run the plant."""
    importers = {_unit(_module_name(path)) for path in MODULES
                 if any(module.startswith("saddlectl.simulator") for module, _ in _imports(path))}
    assert importers - {"simulator"} <= {"verification", "studies", "cli", "__init__"}, importers


def test_nothing_below_the_runner_writes_files():
    """Only io/ (the writers), the study layer and the CLI open files for writing."""
    allowed = ("saddlectl/io/", "saddlectl/studies/", "saddlectl/cli.py",
               "saddlectl/disk_cache.py")
    calls = ("write_text(", "write_bytes(", "to_netcdf(", "savefig(", "np.savez(", "open(")
    for path in MODULES:
        rel = str(path.relative_to(ROOT))
        if rel.startswith(allowed):
            continue
        text = path.read_text(encoding="utf-8")
        for call in calls:
            for line in text.splitlines():
                code = line.split("#")[0]
                if call in code and ('"w' in code or "'w" in code or call != "open("):
                    pytest.fail(f"{rel} writes a file: {line.strip()}")
