"""Structure rules of the package (docs/architecture.md): layers, private names, module sizes."""

import ast

import pytest

from tests.conftest import ROOT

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


LAYERS = {  # a package may not import from the packages listed for it
    "saddlectl.io": ("saddlectl.control", "saddlectl.protocols", "saddlectl.studies",
                     "saddlectl.stability", "saddlectl.simulator", "saddlectl.cli"),
    "saddlectl.physics": ("saddlectl.control", "saddlectl.protocols", "saddlectl.studies",
                          "saddlectl.stability", "saddlectl.simulator", "saddlectl.symbolic",
                          "saddlectl.io", "saddlectl.cli"),
    "saddlectl.linalg": ("saddlectl.control", "saddlectl.protocols", "saddlectl.studies",
                         "saddlectl.stability", "saddlectl.simulator", "saddlectl.io",
                         "saddlectl.cli"),
    "saddlectl.control": ("saddlectl.studies", "saddlectl.cli", "saddlectl.io"),
    "saddlectl.stability": ("saddlectl.studies", "saddlectl.cli", "saddlectl.control",
                            "saddlectl.protocols"),
    "saddlectl.protocols": ("saddlectl.studies", "saddlectl.cli"),
    "saddlectl.quantum": ("saddlectl.studies", "saddlectl.cli", "saddlectl.control",
                          "saddlectl.protocols", "saddlectl.stability", "saddlectl.simulator",
                          "saddlectl.io"),
    "saddlectl.simulator": ("saddlectl.studies", "saddlectl.cli", "saddlectl.control",
                            "saddlectl.protocols", "saddlectl.stability"),
    "saddlectl.calibration": ("saddlectl.studies", "saddlectl.cli", "saddlectl.simulator",
                              "saddlectl.control", "saddlectl.protocols", "saddlectl.stability",
                              "saddlectl.io"),
}


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_layers_point_one_way(path):
    own = _module_name(path)
    forbidden = next((bad for pkg, bad in LAYERS.items() if own == pkg or own.startswith(pkg + ".")), ())
    for module, _ in _imports(path):
        assert not module.startswith(forbidden), f"{own} imports {module} (layer rule)"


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
