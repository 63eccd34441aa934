"""StudyContext.map: serial, local pool and Dask give the same arrays; chunks; typed payloads."""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from saddlectl import load_model
from saddlectl.io.datasets import read_dataset
from saddlectl.studies import runner
from saddlectl.studies.executors import LocalPoolExecutor, check_payloads, run_tasks
from saddlectl.studies.kinds.radius_vs_omega import RadiusPoint, radius_task
from saddlectl.studies.payloads import setup_json
from saddlectl.studies.registry import StudyContext

ROOT = Path(__file__).resolve().parents[2]
STUDY = ROOT / "studies" / "paper_fig5_radius_vs_omega.yaml"
TINY = {"params.omega_ratios": [0.5, 1.2], "params.plants": ["linear", "full"],
        "params.n_runs": 2, "params.duration_s": 20e-6, "params.average_last_s": 10e-6}


def _run(tmp_path, name, **options):
    prepared = runner.prepare(STUDY, TINY, smoke=True)
    return read_dataset(runner.run(prepared, tmp_path / name, show_progress=False, **options)
                        / "results.nc")


def _same(a, b):
    for name in ("mean_radius_m", "survival_fraction", "task_status"):
        np.testing.assert_array_equal(a[name].values, b[name].values)


def test_radius_vs_omega_serial_local_dask_identical(tmp_path):
    serial = _run(tmp_path, "serial", workers=1)
    assert serial.attrs["executor"] == "serial (in-process)"
    assert list(serial["task_status"].values) == ["ok"] * 4
    assert np.isfinite(serial["survival_fraction"].values).all()
    local = _run(tmp_path, "local", workers=2)
    assert local.attrs["executor"].startswith("local process pool")
    _same(serial, local)
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        dask = _run(tmp_path, "dask", scheduler=cluster.scheduler_address)
    assert dask.attrs["executor"].startswith("dask scheduler")
    _same(serial, dask)


def test_chunks_change_nothing():
    model = load_model(ROOT / "models" / "paper_table1.yaml")
    omega_c = model.omega_c_closed_form()
    tasks = {f"point/{k}": RadiusPoint(setup_json(model), r * omega_c, "linear", 2, 10e-6, 10e-9,
                                       5e-6, 100, 100 + k)
             for k, r in enumerate((0.5, 1.2, 2.0))}
    one = StudyContext(show_progress=False).map(radius_task, tasks)
    with LocalPoolExecutor(2) as pool:
        chunked = StudyContext(show_progress=False, executor=pool).map(radius_task, tasks,
                                                                        chunk_size=2)
    assert list(chunked) == list(tasks)
    for key in tasks:
        np.testing.assert_array_equal(one[key], chunked[key])


@dataclass(frozen=True)
class _Typed:
    x: float


@dataclass
class _Mutable:
    x: float


def _square(item):
    if item.x < 0:
        raise ValueError("negative x")
    return item.x ** 2


def test_typed_payloads_and_failures_per_task_in_a_chunk():
    check_payloads({"a": _Typed(1.0)})
    with pytest.raises(TypeError, match="task 'b': the payload is a _Mutable, expected an "
                                        "instance of a frozen dataclass"):
        check_payloads({"a": _Typed(1.0), "b": _Mutable(2.0)})
    with pytest.raises(TypeError, match="task 'a': the payload is a dict"):
        check_payloads({"a": {"x": 1.0}})
    with pytest.raises(TypeError, match="task 'a': the payload is a list"):
        StudyContext(show_progress=False).map(_square, {"a": [1.0]})
    results = run_tasks(_square, {"a": _Typed(2.0), "b": _Typed(-1.0), "c": _Typed(3.0)},
                        chunk_size=3)
    assert results["a"] == 4.0 and results["c"] == 9.0
    assert results["b"].message == "ValueError: negative x"


def test_the_context_has_no_smoke_switch():
    """One smoke mechanism: the study file's smoke: block (a kind cannot tell smoke runs apart)."""
    assert not hasattr(StudyContext(), "smoke")
    prepared = runner.prepare(ROOT / "studies" / "step_convergence.yaml", smoke=True)
    assert prepared.params.duration_s == pytest.approx(0.25e-3)
