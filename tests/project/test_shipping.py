"""What ships with the package: the setups and studies, ``saddlectl init``, the setup template, the revision.

Issue 25, items 5 and 7. The wheel itself is built and checked by hand (the closing note of the
issue has the commands); here the lookup logic, ``init`` and the build record are tested.
"""

from __future__ import annotations

import ast
import json
import re
import shutil
import subprocess
from typing import get_args

import pytest
import yaml
from pydantic import BaseModel
from testkit import MODELS, ROOT, STUDIES

import saddlectl
from saddlectl.cli import main
from saddlectl.config.loading import load_setup
from saddlectl.config.schema import Setup
from saddlectl.errors import ConfigError
from saddlectl.io import run_record, shipped
from saddlectl.studies import runner
from saddlectl.studies.project import MY_SETUP, MY_STUDY, init_project

GIT = shutil.which("git")


def run_cli(capsys, *args):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def schema_keys(model: type[BaseModel], prefix: str = "") -> list[str]:
    """Every dotted key of a pydantic model, walked here independently of the template's own walk."""
    keys = []
    for name, info in model.model_fields.items():
        keys.append(prefix + name)
        stack, subs = [info.annotation], []
        while stack:
            annotation = stack.pop()
            if isinstance(annotation, type) and issubclass(annotation, BaseModel):
                subs.append(annotation)
            else:
                stack += list(get_args(annotation))
        for sub in subs:
            keys += schema_keys(sub, f"{prefix}{name}.")
    return keys


# ------------------------------------------------------------------------------ the shipped files
def test_the_package_finds_its_models_and_studies():
    # a checkout or an editable install has no _shipped/ folder and reads the repository's folders
    installed = shipped.SHIPPED_DIR.is_dir()
    assert shipped.shipped_folder() == (shipped.SHIPPED_DIR if installed else ROOT)
    assert (shipped.build_info() is not None) == installed
    found = shipped.shipped_folder()
    for name in shipped.SHIPPED_FOLDERS:
        assert sorted(p.name for p in (found / name).glob("*.yaml")) == \
            sorted(p.name for p in (ROOT / name).glob("*.yaml"))


def test_an_installed_package_reads_its_shipped_folder(tmp_path, monkeypatch):
    package = tmp_path / "site-packages" / "saddlectl"
    for name in ("models", "studies"):
        (package / "_shipped" / name).mkdir(parents=True)
    monkeypatch.setattr(shipped, "PACKAGE_DIR", package)
    monkeypatch.setattr(shipped, "SHIPPED_DIR", package / "_shipped")
    assert shipped.shipped_folder() == package / "_shipped"
    shutil.rmtree(package / "_shipped" / "studies")
    with pytest.raises(ConfigError, match=r"carries no shipped setups and studies .*reinstall") as info:
        shipped.shipped_folder()
    assert "\n" not in str(info.value)
    # a folder with models/ and studies/ but no pyproject.toml is not taken for a checkout
    for name in ("models", "studies"):
        (package.parent / name).mkdir()
    with pytest.raises(ConfigError, match="carries no shipped"):
        shipped.shipped_folder()
    (package.parent / "pyproject.toml").write_text("[project]\n")
    assert shipped.shipped_folder() == package.parent


def test_setup_py_ships_every_folder_the_lookup_reads():
    text = (ROOT / "setup.py").read_text()
    assert "shipped.SHIPPED_FOLDERS" in text and "shipped.BUILD_INFO_FILE" in text
    manifest = [line.strip() for line in (ROOT / "MANIFEST.in").read_text().splitlines()]
    for name in shipped.SHIPPED_FOLDERS:  # an sdist carries them too
        assert f"graft {name}" in manifest, name
    # setup.py loads saddlectl/io/shipped.py by path, without saddlectl's dependencies
    tree = ast.parse((ROOT / "saddlectl" / "io" / "shipped.py").read_text())
    top = [n for n in tree.body if isinstance(n, ast.Import | ast.ImportFrom)]
    modules = [a.name for n in top if isinstance(n, ast.Import) for a in n.names]
    modules += [n.module for n in top if isinstance(n, ast.ImportFrom)]
    assert all(m.split(".")[0] in {"__future__", "json", "subprocess", "pathlib"} for m in modules)


def test_no_posix_only_import_at_module_level():
    posix_only = {"fcntl", "termios", "pwd", "grp", "resource", "msvcrt", "winreg"}
    for path in sorted((ROOT / "saddlectl").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in tree.body:
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            bad = [n for n in names if n.split(".")[0] in posix_only]
            assert not bad, f"{path.relative_to(ROOT)} imports {bad} at module level"


# ------------------------------------------------------------------------------- the git revision
def test_revision_from_the_build_record_then_git_then_unknown(tmp_path, monkeypatch):
    monkeypatch.setattr(shipped, "SHIPPED_DIR", tmp_path / "_shipped")
    (tmp_path / "_shipped").mkdir()
    (tmp_path / "_shipped" / shipped.BUILD_INFO_FILE).write_text('{"git_revision": "abc123-dirty"}\n')
    assert run_record.git_revision() == "abc123-dirty"
    assert run_record.provenance("s", "m", 0, False, "k")["git_revision"] == "abc123-dirty"
    (tmp_path / "_shipped" / shipped.BUILD_INFO_FILE).write_text('{"git_revision": ""}\n')
    assert run_record.git_revision() == "unknown"  # never an empty string
    (tmp_path / "_shipped" / shipped.BUILD_INFO_FILE).unlink()
    monkeypatch.setattr(run_record, "PACKAGE_DIR", tmp_path / "not-a-checkout" / "saddlectl")
    assert run_record.git_revision() == "unknown"


@pytest.mark.skipif(GIT is None, reason="git is not installed")
def test_checkout_revision_names_head_and_changes(tmp_path):
    repo = tmp_path / "repo"
    (repo / "sub").mkdir(parents=True)
    (repo / "a.txt").write_text("1\n")

    def git(*args):
        return subprocess.run([GIT, "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t",
                               *args], capture_output=True, text=True, check=True).stdout.strip()

    git("init", "-q")
    git("add", "a.txt")
    git("commit", "-qm", "one")
    head = git("rev-parse", "HEAD")
    assert re.fullmatch(r"[0-9a-f]{40}", head)
    assert shipped.checkout_revision(repo) == head
    (repo / "untracked.txt").write_text("x")
    assert shipped.checkout_revision(repo) == head  # untracked files do not make it dirty
    (repo / "a.txt").write_text("2\n")
    assert shipped.checkout_revision(repo) == head + "-dirty"
    assert shipped.checkout_revision(repo / "sub") is None  # inside a checkout, not its top
    assert shipped.checkout_revision(tmp_path) is None  # no checkout at all


# ------------------------------------------------------------------------------------- init
def test_init_writes_every_setup_and_study_pointing_into_its_models(tmp_path, capsys):
    proj = tmp_path / "proj"
    code, out, err = run_cli(capsys, "init", proj)
    assert code == 0 and err == ""
    assert f"next: saddlectl run {proj / 'studies' / 'quickstart.yaml'} --smoke" in out
    models = sorted(p.name for p in MODELS.glob("*.yaml"))
    studies = sorted(p.name for p in STUDIES.glob("*.yaml"))
    assert sorted(p.name for p in (proj / "models").iterdir()) == sorted([*models, MY_SETUP])
    assert sorted(p.name for p in (proj / "studies").iterdir()) == sorted([*studies, MY_STUDY])
    for name in models:
        assert (proj / "models" / name).read_text() == (MODELS / name).read_text()
    for path in (proj / "studies").iterdir():
        model = yaml.safe_load(path.read_text())["model"]
        resolved = (path.parent / model).resolve()
        assert resolved.parent == (proj / "models").resolve() and resolved.is_file(), (path, model)
        if path.name != MY_STUDY:  # everything but the model line is the shipped study
            shipped_text = (STUDIES / path.name).read_text()
            strip = re.compile(r"^model:.*$", re.MULTILINE)
            assert strip.sub("", path.read_text()) == strip.sub("", shipped_text)
    assert yaml.safe_load((proj / "studies" / MY_STUDY).read_text())["model"] == f"../models/{MY_SETUP}"
    for study in ("quickstart.yaml", MY_STUDY, "paper_fig9_lqg_cooling.yaml"):
        assert runner.prepare(proj / "studies" / study, smoke=True).study.model.startswith("../models/")


def test_init_refuses_a_folder_that_is_not_empty(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    code, out, err = run_cli(capsys, "init", tmp_path)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("saddlectl: error: init: ") and str(tmp_path) in err
    assert "not empty" in err
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]  # nothing written
    code, _, err = run_cli(capsys, "init", tmp_path / "notes.txt")
    assert code == 2 and err.count("\n") == 1 and "is not a directory" in err
    (tmp_path / "empty").mkdir()
    files = saddlectl.init_project(tmp_path / "empty")  # an empty folder is fine
    assert files.folder == tmp_path / "empty" and files.setups[-1].name == MY_SETUP
    assert files.studies[-1].name == MY_STUDY


def test_my_setup_template_loads_and_names_every_key(tmp_path, capsys):
    files = init_project(tmp_path / "proj")
    template = files.folder / "models" / MY_SETUP
    text = template.read_text()
    mine, table1 = load_setup(template), load_setup(MODELS / "paper_table1.yaml")
    assert mine.name == "my_setup"
    assert mine.model_dump(exclude={"name", "description"}) == table1.model_dump(
        exclude={"name", "description"})
    code, out, _ = run_cli(capsys, "info", template)
    assert code == 0 and "my_setup" in out
    keys = schema_keys(Setup)
    assert {"particle.radius", "beam.modes.frequency_shift", "noise.pointing.axes",
            "detection.efficiency.z", "beam.focusing.filling_factor"} <= set(keys)
    for key in keys:
        leaf = key.split(".")[-1]
        assert re.search(rf"(^|[ #;]){leaf}:", text, re.MULTILINE), f"{key} is not in {MY_SETUP}"
    # units and defaults are stated
    assert re.search(r"# sphere radius \[m\]; any two of radius, mass, density \(the third follows\); "
                     r"at most half the waist;[\s#]+>= 1e-09; <= 1.0\n  radius: 150 nm", text)
    assert "# [Pa]; required; >= 1e-15; <= 10000000.0\n  pressure: 10 mbar" in text
    assert "frequency at which S = psd [Hz]; default: 1.0; > 0" in text


def test_a_commented_section_of_the_template_is_ready_to_uncomment(tmp_path):
    text = init_project(tmp_path / "proj").setups[-1].read_text()
    lines = text.splitlines()
    start = lines.index("# detection:")
    end = next(i for i in range(start + 1, len(lines)) if not lines[i].startswith(("  ", "# ")))
    key_line = re.compile(r"^(\s*)# ([a-z_]+:.*)$")  # a commented key (its description is not)
    block = [key_line.sub(r"\1\2", line) for line in lines[start:end] if key_line.match(line)]
    data = yaml.safe_load("\n".join(block))
    assert data == {"detection": {"efficiency": {"x": 0.01, "y": 0.01, "z": 0.001}}}


def test_shipped_build_record_is_json_with_a_revision(tmp_path, monkeypatch):
    # the format setup.py writes and build_info() reads
    (tmp_path / shipped.BUILD_INFO_FILE).write_text(json.dumps({"git_revision": "f" * 40}) + "\n")
    monkeypatch.setattr(shipped, "SHIPPED_DIR", tmp_path)
    assert shipped.build_info() == {"git_revision": "f" * 40}
    (tmp_path / shipped.BUILD_INFO_FILE).write_text("{broken")
    assert shipped.build_info() is None
