"""Executors (serial, local pool, Dask LocalCluster) give identical results; checkpoint and --resume."""

import contextlib
import json
import warnings

import numpy as np
import pytest
from testkit import STUDIES

from saddlectl.cli import main
from saddlectl.config.loading import validate
from saddlectl.errors import ConfigError, ConfigWarning
from saddlectl.io.datasets import read_dataset
from saddlectl.studies import executors
from saddlectl.studies import map_tasks as maps
from saddlectl.studies.executors import (
    Checkpoint,
    DaskExecutor,
    ExecutorSpec,
    LocalPoolExecutor,
    SerialExecutor,
    TaskFailure,
    make_executor,
    run_tasks,
)
from saddlectl.studies.runner import Study

STUDY = STUDIES / "map_ellipticity.yaml"


def map_tasks(table1, n_columns=3):
    oc = table1.omega_c_closed_form()
    grid = maps.MapGrid(table1.setup.model_dump_json(), "beam.ellipticity", "omega_ratio", oc, oc)
    tasks = {f"map/{i}": maps.MapColumn(grid, float(e), (0.6, 0.93, 1.5))
             for i, e in enumerate(np.linspace(0.0, 0.3, n_columns))}
    tasks["broken"] = maps.ReferencePoint("{}")  # not a column: raises AttributeError inside the task
    return tasks


@pytest.fixture(scope="module")
def serial_results(table1):
    return run_tasks(maps.evaluate_column, map_tasks(table1), executor=SerialExecutor())


def check_same(results, reference):
    assert list(results) == list(reference)
    for key, ref in reference.items():
        if isinstance(ref, TaskFailure):
            assert isinstance(results[key], TaskFailure)
            assert results[key].message == ref.message
        else:
            assert results[key] == ref  # identical, not merely close


def test_a_failing_task_is_a_failure_not_an_abort(serial_results):
    broken = serial_results["broken"]
    assert isinstance(broken, TaskFailure) and broken.message.startswith("AttributeError")
    column = serial_results["map/2"]
    assert column["status"] == ["ok"] * 3
    assert column["stable"] == [False, False, True]


def test_local_process_pool_gives_identical_results(table1, serial_results):
    with LocalPoolExecutor(2) as pool:
        results = run_tasks(maps.evaluate_column, map_tasks(table1), executor=pool)
    check_same(results, serial_results)


def test_dask_local_cluster_gives_identical_results(table1, serial_results, tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        with DaskExecutor(cluster.scheduler_address) as dask:
            assert dask.workers == 2
            results = run_tasks(maps.evaluate_column, map_tasks(table1), executor=dask)
        check_same(results, serial_results)
        # the same study through the CLI: --scheduler gives the in-process dataset
        local, remote = tmp_path / "local", tmp_path / "dask"
        assert main(["run", str(STUDY), "--smoke", "--out", str(local), "--no-progress"]) == 0
        assert main(["run", str(STUDY), "--smoke", "--out", str(remote), "--no-progress",
                     "--scheduler", cluster.scheduler_address]) == 0
    capsys.readouterr()
    a = read_dataset(local / STUDY.stem / "results.nc")
    b = read_dataset(remote / STUDY.stem / "results.nc")
    assert a.attrs["executor"] == "serial (in-process)"
    assert b.attrs["executor"].startswith("dask scheduler")
    for name in ("growth_rate_per_s", "max_abs_multiplier", "stable", "status",
                 "omega_c_linearised_rad_s"):
        np.testing.assert_array_equal(a[name].values, b[name].values)


def test_checkpoint_interrupt_and_resume_recomputes_nothing_done(tmp_path, table1, serial_results):
    tasks = map_tasks(table1)
    path = tmp_path / "checkpoint.jsonl"
    calls = []

    def interrupted(item):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(item.x_value)
        return maps.evaluate_column(item)

    with pytest.raises(KeyboardInterrupt):
        run_tasks(interrupted, tasks, checkpoint=Checkpoint(path, "abc"))
    assert len(path.read_text().splitlines()) == 3  # header and two finished tasks

    computed = []

    def counting(item):
        computed.append(getattr(item, "x_value", None))
        return maps.evaluate_column(item)

    resumed = Checkpoint(path, "abc", resume=True)
    assert resumed.loaded == 2
    results = run_tasks(counting, tasks, checkpoint=resumed)
    assert len(computed) == len(tasks) - 2 and not set(computed) & set(calls)
    check_same(results, serial_results)
    # a completed checkpoint: nothing at all is recomputed, the failed task is retried
    computed.clear()
    run_tasks(counting, tasks, checkpoint=Checkpoint(path, "abc", resume=True))
    assert computed == [None]  # only the broken task
    with pytest.raises(ConfigError, match="written for different study parameters"):
        Checkpoint(path, "other", resume=True)
    assert Checkpoint(path, "other").loaded == 0  # without resume: start again


def test_cli_resume_after_an_interruption(tmp_path, capsys, monkeypatch):
    out = tmp_path / "res"
    args = ["run", str(STUDY), "--smoke", "--out", str(out), "--no-progress"]
    assert main(args) == 0
    clean = read_dataset(out / STUDY.stem / "results.nc")
    n_columns = clean.sizes["beam_ellipticity"]

    original = maps.evaluate_column
    calls = []

    def interrupted(item):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(item.x_value)
        return original(item)

    monkeypatch.setattr(maps, "evaluate_column", interrupted)
    assert main([*args, "--overwrite"]) == 130  # a second run into the finished folder
    assert "interrupted" in capsys.readouterr().err

    computed = []

    def counting(item):
        computed.append(item.x_value)
        return original(item)

    monkeypatch.setattr(maps, "evaluate_column", counting)
    assert main([*args, "--resume"]) == 0
    assert len(computed) == n_columns - 2
    resumed = read_dataset(out / STUDY.stem / "results.nc")
    assert resumed.attrs["resumed_tasks"] == 2
    for name in ("growth_rate_per_s", "stable", "status"):
        np.testing.assert_array_equal(resumed[name].values, clean[name].values)

    computed.clear()
    assert main([*args, "--resume"]) == 0
    assert computed == []  # everything was done
    code = main([*args, "--resume", "--set", "params.omega_ratio=1.4"])
    err = capsys.readouterr().err
    assert code == 2 and "written for different study parameters" in err and err.count("\n") == 1


def test_executor_choice_and_errors(monkeypatch, capsys, tmp_path):
    assert isinstance(make_executor(None, default="serial"), SerialExecutor)
    assert isinstance(make_executor(ExecutorSpec(kind="local", workers=1)), SerialExecutor)
    pool = make_executor(ExecutorSpec(kind="local", workers=3))
    assert isinstance(pool, LocalPoolExecutor) and pool.workers == 3
    assert isinstance(make_executor(None, workers=2), LocalPoolExecutor)
    with pytest.raises(ConfigError, match=r"^executor\.address: a dask executor needs"):
        validate(Study, {"name": "s", "kind": "stability", "model": "m.yaml",
                         "executor": {"kind": "dask"}})
    with pytest.raises(ConfigError, match="--workers: got 0"):
        make_executor(None, workers=0)
    monkeypatch.setattr(executors, "DASK_TIMEOUT_S", 1.0)
    code = main(["run", str(STUDY), "--smoke", "--no-progress", "--out", str(tmp_path),
                 "--scheduler", "tcp://127.0.0.1:9"])
    err = capsys.readouterr().err
    assert code == 2 and "cannot connect to the Dask scheduler" in err and err.count("\n") == 1
    assert not list(tmp_path.iterdir())  # nothing written


def test_checkpoint_round_trips_arrays(tmp_path):
    path = tmp_path / "c.jsonl"
    ck = Checkpoint(path, "f")
    value = {"a": np.arange(3.0), "b": np.array([1 + 2j]), "c": float("nan"), "d": [True, "x"]}
    ck.record("k", value)
    with open(path, "a") as fh:
        fh.write('{"key": "cut sho')  # a line cut by an interruption is ignored
    back = Checkpoint(path, "f", resume=True).done["k"]
    np.testing.assert_array_equal(back["a"], value["a"])
    np.testing.assert_array_equal(back["b"], value["b"])
    assert np.isnan(back["c"]) and back["d"] == [True, "x"]
    assert json.loads(path.read_text().splitlines()[0])["fingerprint"] == "f"


# --------------------------------------------------------- checkpoint integrity (issue 26, item 6)
def _edit_value(name, change):
    """An edit of one field of a column record's value, the checksum left as it was."""
    def edit(line):
        entry = json.loads(line)
        entry["record"]["value"][name] = change(entry["record"]["value"][name])
        return json.dumps(entry)
    return edit


def _edit_first_number(line):
    """A hand edit of one digit of the first number of the record (a valid JSON line)."""
    i = line.index('"growth_rate_per_s": [') + len('"growth_rate_per_s": [')
    digit = line[i + 1]
    return line[:i + 1] + ("1" if digit != "1" else "2") + line[i + 2:]


EDITS = {
    "a string value": _edit_value("growth_rate_per_s", lambda v: "fast"),
    "a column of the wrong length": _edit_value("stable", lambda v: v[:-1]),
    "null": _edit_value("max_abs_multiplier", lambda v: None),
    "an edited number": _edit_first_number,
    "not JSON": lambda line: line[: len(line) // 2] + "}",
    "no checksum": lambda line: json.dumps(json.loads(line)["record"]),
}


@pytest.mark.parametrize("edit", list(EDITS))
def test_an_edited_record_is_recomputed_with_one_note(tmp_path, table1, serial_results, edit):
    tasks = map_tasks(table1)
    path = tmp_path / "checkpoint.jsonl"
    run_tasks(maps.evaluate_column, tasks, checkpoint=Checkpoint(path, "abc"))
    lines = path.read_text().splitlines()
    assert all(json.loads(line)["checksum"] for line in lines[1:])
    target = next(i for i, line in enumerate(lines) if '"key": "map/1"' in line)
    edited = EDITS[edit](lines[target])
    assert edited != lines[target]
    lines[target] = edited
    path.write_text("\n".join(lines) + "\n")

    computed = []

    def counting(item):
        computed.append(getattr(item, "x_value", None))
        return maps.evaluate_column(item)

    with pytest.warns(ConfigWarning) as notes:
        resumed = Checkpoint(path, "abc", resume=True)
    assert [str(n.message) for n in notes] == [
        f"--resume: {path}: 1 of 3 task records are damaged or were edited (unreadable, or the "
        "checksum does not match) and are recomputed"]
    assert resumed.loaded == 2 and "map/1" not in resumed.done
    results = run_tasks(counting, tasks, checkpoint=resumed)
    assert computed == [tasks["map/1"].x_value, None]  # the edited column and the failed task
    check_same(results, serial_results)
    # the file holds the recomputed record again, with its checksum
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert Checkpoint(path, "abc", resume=True).loaded == 3


def test_a_version_1_checkpoint_is_recomputed_with_one_note(tmp_path):
    path = tmp_path / "checkpoint.jsonl"
    path.write_text('{"fingerprint": "abc", "version": 1}\n{"key": "a", "value": 1.0}\n'
                    '{"key": "b", "value": 2.0}\n')
    with pytest.warns(ConfigWarning, match=r"is a version-1 checkpoint, whose records have no "
                                           r"checksum: its 2 tasks are recomputed$"):
        ck = Checkpoint(path, "abc", resume=True)
    assert ck.done == {} and ck.loaded == 0
    assert path.read_text().startswith('{"fingerprint": "abc", "version": 1}')  # kept until a record
    ck.record("a", 1.0)
    assert path.read_text().splitlines()[0] == '{"fingerprint": "abc", "version": 2}'


def test_cli_resume_recomputes_an_edited_record(tmp_path, capsys, monkeypatch):
    out = tmp_path / "res"
    args = ["run", str(STUDY), "--smoke", "--out", str(out), "--no-progress"]
    assert main(args) == 0
    clean = read_dataset(out / STUDY.stem / "results.nc")
    path = out / STUDY.stem / "checkpoint.jsonl"
    lines = path.read_text().splitlines()
    target = next(i for i, line in enumerate(lines) if '"key": "map/2"' in line)
    lines[target] = _edit_first_number(lines[target])
    path.write_text("\n".join(lines) + "\n")
    capsys.readouterr()

    original = maps.evaluate_column
    computed = []
    monkeypatch.setattr(maps, "evaluate_column", lambda item: computed.append(1) or original(item))
    assert main([*args, "--resume"]) == 0
    err = capsys.readouterr().err
    assert err == (f"saddlectl: warning: --resume: {path}: 1 of {len(lines) - 1} task records are "
                   "damaged or were edited (unreadable, or the checksum does not match) and are "
                   "recomputed\n")
    assert computed == [1]
    resumed = read_dataset(out / STUDY.stem / "results.nc")
    assert resumed.attrs["resumed_tasks"] == len(lines) - 2
    for name in ("growth_rate_per_s", "max_abs_multiplier", "stable", "status"):
        np.testing.assert_array_equal(resumed[name].values, clean[name].values)


def bad_input_point(table1):
    """A typed payload whose task raises ConfigError at once: a detection efficiency of 2."""
    from saddlectl.verification.designs import OccupationPoint

    omega = 1.5 * table1.omega_c_closed_form()
    return OccupationPoint(table1.setup.model_dump_json(), omega, 12 * omega / np.pi, 1e-3,
                           (2.0, 2.0, 2.0), "periodic/occupation/0.1", 0, 2, 1e-6, 0.0, 1)


@pytest.mark.parametrize("kind", ["serial", "local", "dask"])
def test_a_config_error_in_a_task_is_raised_unchanged(table1, kind):
    """Bad input found inside a task is not a per-task failure: run_tasks raises the task's
    ConfigError itself (type and message), whether it came from this process, a pool worker or a
    Dask worker (pickled back), and keeps the tasks finished before it in the checkpoint."""
    from saddlectl.verification.designs import check_occupation_point

    tasks = {"bad": bad_input_point(table1)}
    with contextlib.ExitStack() as stack:
        if kind == "serial":
            executor = SerialExecutor()
        elif kind == "local":
            executor = stack.enter_context(LocalPoolExecutor(2))
        else:
            distributed = pytest.importorskip("distributed")
            cluster = stack.enter_context(distributed.LocalCluster(
                n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None))
            executor = stack.enter_context(DaskExecutor(cluster.scheduler_address))
        with pytest.raises(ConfigError, match=r"^detection\.efficiency\.x: ") as raised:
            run_tasks(check_occupation_point, tasks, executor=executor)
    assert type(raised.value) is ConfigError


def test_tasks_before_a_config_error_stay_in_the_checkpoint(table1, tmp_path):
    from saddlectl.verification.designs import check_occupation_point

    column = map_tasks(table1, n_columns=1)["map/0"]
    path = tmp_path / "checkpoint.jsonl"

    def task(item):
        return (maps.evaluate_column(item) if isinstance(item, maps.MapColumn)
                else check_occupation_point(item))

    with pytest.raises(ConfigError, match=r"^detection\.efficiency\.x: "):
        run_tasks(task, {"map/0": column, "bad": bad_input_point(table1), "map/1": column},
                  checkpoint=Checkpoint(path, "abc"))
    assert list(Checkpoint(path, "abc", resume=True).done) == ["map/0"]


def test_cli_a_config_error_in_a_task_is_one_line_and_exit_2(tmp_path, capsys):
    """A trajectories study whose integrator step the simulator refuses inside the task: one line
    naming dt_s, exit 2 (it was a traceback of a SaddlectlError)."""
    study = tmp_path / "bad_step.yaml"
    study.write_text(json.dumps({
        "name": "bad_step", "kind": "trajectories", "seed": 0,
        "model": str(STUDIES.parent / "models" / "paper_table1.yaml"),
        "params": {"omega_ratios": [0.5], "duration_s": 2e-4, "dt_s": 1e-5, "save_every": 1,
                   "show_last_s": 1e-4}}))
    code = main(["run", str(study), "--out", str(tmp_path / "out"), "--no-progress", "--workers", "1"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("saddlectl: error: dt_s: got 1e-05 s, too large") and err.count("\n") == 1
