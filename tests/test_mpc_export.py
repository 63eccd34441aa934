"""``saddlectl export-mpc``: the C solver of an expansion_mpc study, compiled and checked against Python."""

import json
import shutil
import subprocess

import numpy as np
import pytest
import yaml

from saddlectl.cli import main
from saddlectl.config.loading import validate
from saddlectl.config.schema import Setup
from saddlectl.control.mpc import MpcController
from saddlectl.io.datasets import read_dataset
from saddlectl.model import TrapModel
from saddlectl.studies.kinds.expansion import MpcParams, mpc_problem
from tests.conftest import STUDIES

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
