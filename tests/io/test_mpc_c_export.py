"""``saddlectl export-mpc``: the C solver of an expansion_mpc study, compiled and checked against Python."""

import errno
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from testkit import STUDIES

from saddlectl.cli import main
from saddlectl.config.loading import validate
from saddlectl.config.schema import Setup
from saddlectl.control.mpc import MpcController
from saddlectl.io.datasets import read_dataset
from saddlectl.model import TrapModel
from saddlectl.studies.expansion_setup import MpcParams, mpc_problem

COMPILER = shutil.which("cc") or shutil.which("gcc")


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("mpc_results")
    assert main(["run", str(STUDIES / "expansion_mpc.yaml"), "--smoke", "--no-progress", "--out",
                 str(out)]) == 0
    return out / "expansion_mpc"


def _controller(results_dir, **settings):
    ds = read_dataset(results_dir / "results.nc")
    params = MpcParams.model_validate_json(str(ds.attrs["params_json"]))
    model = TrapModel(validate(Setup, yaml.safe_load(str(ds.attrs["setup_yaml"]))))
    lgm, setup, _, protocol, _, mpc_settings, _ = mpc_problem(model, params)
    mpc_settings = type(mpc_settings)(**{**mpc_settings.__dict__, **settings})
    return MpcController(lgm, protocol, mpc_settings, 1, setup.covariance0), setup.covariance0


@pytest.mark.skipif(COMPILER is None, reason="no C compiler on this machine")
def test_exported_c_solver_matches_the_python_controller(results, tmp_path, capsys):
    out = tmp_path / "c"
    assert main(["export-mpc", str(results), "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["horizon"] == 12 and manifest["samples"] > 0
    subprocess.run([COMPILER, "-O2", "-std=c99", "-Wall", "-Werror", "-o", str(out / "mpc"),
                    str(out / "main.c"), str(out / "saddlectl_mpc.c"), "-lm"], check=True)
    # the reference at Clarabel tolerance 1e-12: at 1e-10 its own inputs move by up to 1.9e-6 on
    # the most constrained case here, the exported solver's by 1.9e-8
    controller, cov0 = _controller(results, tolerance=1e-12)
    feedback = controller.protocol.feedback_on(controller.plant.times_s)
    rng = np.random.default_rng(16)
    chol = np.linalg.cholesky(cov0)
    ks = [k for k in (0, 3, 8, 13) if feedback[k]]
    cases = [(k, chol @ rng.normal(size=6) * scale) for k in ks for scale in (0.3, 1.0, 3.0, 10.0)]
    off = int(np.flatnonzero(~feedback)[0])
    cases.append((off, chol @ rng.normal(size=6)))
    text = "".join(f"{k} " + " ".join(f"{v:.17g}" for v in x) + "\n" for k, x in cases)
    run = subprocess.run([str(out / "mpc")], input=text, capture_output=True, text=True, check=True)
    lines = [line.split() for line in run.stdout.splitlines()]
    assert len(lines) == len(cases)
    statuses = [int(line[3]) for line in lines]
    assert statuses[-1] == 2 and [float(v) for v in lines[-1][:3]] == [0.0, 0.0, 0.0]
    assert 0 in statuses and 1 in statuses  # certified optima and interior-point solves
    assert -1 not in statuses
    limit = controller.force_limit_N
    for (k, x), line in zip(cases[:-1], lines[:-1], strict=True):
        force_c = np.array([float(v) for v in line[:3]])
        force_py = controller.solve(k, x)
        assert np.all(np.abs(force_c) <= limit)
        scale = max(np.max(np.abs(force_py)), 1e-9 * limit)
        assert np.max(np.abs(force_c - force_py)) / scale < 1e-6, (k, force_c, force_py)


def test_export_mpc_refuses_another_kind(tmp_path, capsys):
    folder = tmp_path / "quick"
    assert main(["run", str(STUDIES / "quickstart.yaml"), "--smoke", "--no-progress", "--out",
                 str(folder)]) == 0
    results_dir = next(p for p in folder.iterdir() if p.is_dir())
    assert main(["export-mpc", str(results_dir), "--out", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert "export-mpc expects an expansion_mpc study" in err and len(err.strip().splitlines()) == 1


# ------------------------------------------------ stored attributes and unusable targets (issue 26.4)
def _edited_copy(results_dir, tmp_path, name, value):
    """A copy of the results folder whose results.nc has the attribute ``name`` set to ``value``
    (``None``: removed, a callable: applied to the stored text)."""
    import h5py

    folder = tmp_path / "expansion_mpc"
    shutil.copytree(results_dir, folder)
    with h5py.File(folder / "results.nc", "r+") as f:
        if value is None:
            del f.attrs[name]
        else:
            f.attrs[name] = value(str(f.attrs[name])) if callable(value) else value
    return folder


def _json_edit(**changes):
    return lambda text: json.dumps({**json.loads(text), **changes})


@pytest.mark.parametrize(("name", "value", "reason"), [
    ("params_json", None, "missing (saddlectl run records it"),
    ("params_json", "{not json", "not valid JSON (Expecting property name"),
    ("params_json", "[1, 2]", "got JSON list, expected a mapping"),
    ("params_json", 5, "got a int64, expected JSON text"),
    ("params_json", _json_edit(horizon="twelve"), "horizon: got 'twelve'"),
    ("params_json", _json_edit(horizon=None), "horizon: got None"),
    ("params_json", _json_edit(sample_rate_hz=float("nan")), "sample_rate_hz"),
    ("setup_yaml", None, "missing (saddlectl run records it"),
    ("setup_yaml", "laser: [unclosed", "invalid YAML"),
    ("setup_yaml", "- a\n- b\n", "expected a mapping of keys to values, got list"),
    ("setup_yaml", lambda text: text.replace("power:", "power: -1 #", 1), "laser.power"),
])
def test_edited_stored_attributes_are_one_line_before_the_rebuild(results, tmp_path, capsys,
                                                                  monkeypatch, name, value, reason):
    from saddlectl.studies import export_mpc as export_mpc_module

    folder = _edited_copy(results, tmp_path, name, value)
    rebuilt = []
    monkeypatch.setattr(export_mpc_module, "mpc_problem", lambda *a: rebuilt.append(1))
    code = main(["export-mpc", str(folder), "--out", str(tmp_path / "c")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"saddlectl: error: {folder / 'results.nc'}: attribute {name}: "), err
    assert reason in err and not rebuilt


def test_export_mpc_on_a_full_disk_or_an_unusable_target(results, tmp_path, capsys, monkeypatch):
    from testkit import FULL, full_disk, leftovers

    out = tmp_path / "c"
    full_disk(monkeypatch, "saddlectl_mpc.c.tmp")
    assert main(["export-mpc", str(results), "--out", str(out)]) == 2
    assert capsys.readouterr().err == (f"saddlectl: error: cannot write {out / 'saddlectl_mpc.c'} "
                                       f"({FULL}); nothing written\n")
    assert list(out.iterdir()) == [] and leftovers(out) == []
    monkeypatch.undo()

    from saddlectl.studies import export_mpc as export_mpc_module

    rebuilt = []
    monkeypatch.setattr(export_mpc_module, "mpc_problem", lambda *a: rebuilt.append(1))
    if Path("/proc").is_dir():  # a pseudo file system
        assert main(["export-mpc", str(results), "--out", "/proc/saddlectl-mpc"]) == 2
        assert "--out: cannot create /proc/saddlectl-mpc (" in capsys.readouterr().err

    def read_only(self, data):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(Path, "write_bytes", read_only)  # the write probe (root writes anywhere)
    assert main(["export-mpc", str(results), "--out", str(tmp_path / "ro")]) == 2
    assert capsys.readouterr().err == (f"saddlectl: error: --out: cannot write to {tmp_path / 'ro'} "
                                       "(Read-only file system)\n")
    assert not rebuilt
