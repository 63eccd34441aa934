"""Results are not lost by a re-run, a re-export or a failing write (issue 25, item 6; issue 26, 4, 6).

A run into a folder holding finished results, or the checkpoint of an interrupted run, is refused
(exit 2, one line) unless ``--overwrite`` or ``--resume``; ``export-gains`` and ``export-mpc`` take
``--out`` and refuse to overwrite earlier files without ``--force`` (``export-gains`` also
``--overwrite``, which keeps its checks). A write that fails (a full disk, a removed folder) is one
line naming the path and the reason, and leaves no partial or temporary file.

A full disk is simulated by :func:`full_disk` (``os.write`` fails with ENOSPC for one file, found by
its ``/proc/self/fd`` link), or is real: ``/dev/full`` behind a symbolic link.
"""

from __future__ import annotations

import dataclasses
import errno
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from testkit import FULL, STUDIES, alter, full_disk, leftovers

from saddlectl.cli import export_checked_gains, main
from saddlectl.errors import ConfigError, OutputError
from saddlectl.io import design_dataset
from saddlectl.io.datasets import read_dataset, write_dataset
from saddlectl.io.mpc_c_export import MPC_FILES
from saddlectl.io.output_folder import write_files
from saddlectl.studies import export_mpc as export_mpc_module
from saddlectl.studies import map_tasks as maps
from saddlectl.studies import runner

QUICK = STUDIES / "quickstart.yaml"
MAP = STUDIES / "map_ellipticity.yaml"
def run_cli(capsys, *args):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def one_line_error(err):
    assert err.count("\n") == 1 and err.startswith("saddlectl: error: "), err
    assert "Traceback" not in err
    return err


def quick(capsys, out, *extra):
    return run_cli(capsys, "run", QUICK, "--smoke", "--no-progress", "--out", out, *extra)


def snapshot(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")}


# --------------------------------------------------------------------------------------- run
def test_a_second_run_is_refused_before_computing(tmp_path, capsys, monkeypatch):
    assert quick(capsys, tmp_path, "--set", "params.n_omega=7")[0] == 0
    folder = tmp_path / "quickstart"
    before = snapshot(folder)
    assert {"results.nc", "summary.json"} <= set(before)
    code, out, err = quick(capsys, tmp_path, "--set", "params.n_omega=9")
    assert code == 2 and out == ""
    one_line_error(err)
    assert f"--out: {folder} already holds the results of a finished run" in err
    assert "--overwrite" in err and "--resume" in err
    assert snapshot(folder) == before  # untouched

    # nothing is computed (the library call), and summary.json alone also marks a finished run
    computed = []
    prepared = runner.prepare(QUICK, smoke=True)
    prepared = dataclasses.replace(prepared, kind=dataclasses.replace(
        prepared.kind, compute=lambda *a: computed.append(1)))
    (folder / "results.nc").unlink()
    with pytest.raises(ConfigError, match=r"already holds the results of a finished run \(summary.json\)"):
        runner.run(prepared, tmp_path, show_progress=False)
    assert not computed


def test_overwrite_replaces_the_results_once_the_new_ones_are_written(tmp_path, capsys, monkeypatch):
    assert quick(capsys, tmp_path, "--set", "params.n_omega=7")[0] == 0
    folder = tmp_path / "quickstart"
    before = snapshot(folder)

    # the new run fails at its final write: the earlier results stay whole
    def full(ds, path):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(runner, "write_dataset", full)
    code, _, err = quick(capsys, tmp_path, "--overwrite", "--set", "params.n_omega=9")
    assert code == 2 and "No space left on device" in one_line_error(err)
    # the results stay; the checkpoint holds the new run's finished tasks (for --resume)
    after = snapshot(folder)
    assert after.pop(runner.CHECKPOINT_FILE) != before.pop(runner.CHECKPOINT_FILE)
    assert after == before
    assert not (folder / runner.STAGING_DIR).exists()
    monkeypatch.undo()

    code, out, _ = quick(capsys, tmp_path, "--overwrite", "--set", "params.n_omega=9")
    assert code == 0 and f"results written to {folder}/" in out
    assert read_dataset(folder / "results.nc").sizes["omega_ratio"] == 9
    assert json.loads((folder / "summary.json").read_text())["smoke"] is True
    assert not (folder / runner.STAGING_DIR).exists()


def test_resume_into_finished_results_is_allowed(tmp_path):
    prepared = runner.prepare(QUICK, {"params.n_omega": 5}, smoke=True)
    runner.run(prepared, tmp_path, show_progress=False)
    first = read_dataset(tmp_path / "quickstart" / "results.nc")
    runner.run(prepared, tmp_path, show_progress=False, resume=True)
    runner.run(prepared, tmp_path, show_progress=False, overwrite=True)
    again = read_dataset(tmp_path / "quickstart" / "results.nc")
    np.testing.assert_array_equal(again["max_real_part"].values, first["max_real_part"].values)


# ------------------------------------------------------------------------------- export-gains
def test_export_gains_refuses_to_overwrite_without_a_flag(capsys, results):
    assert run_cli(capsys, "export-gains", results, "--format", "json")[0] == 0
    before = (results / "gains.json").read_bytes()
    code, out, err = run_cli(capsys, "export-gains", results, "--format", "json")
    assert code == 2 and out == ""
    one_line_error(err)
    assert f"--out: {results} already holds gains.json; nothing written" in err
    assert "--overwrite (or --force)" in err
    assert (results / "gains.json").read_bytes() == before
    for flag in ("--overwrite", "--force"):
        code, out, err = run_cli(capsys, "export-gains", results, "--format", "json", flag)
        assert code == 0 and err == "" and f"wrote {results / 'gains.json'}" in out
    # a fixed-point export also writes its report: both names are checked
    assert run_cli(capsys, "export-gains", results, "--format", "npz", "--fixed-point", "Q3.28")[0] == 0
    (results / "gains.npz").unlink()
    code, _, err = run_cli(capsys, "export-gains", results, "--format", "npz", "--fixed-point", "Q3.28")
    assert code == 2 and "already holds gains_fixed_point.json" in one_line_error(err)


def test_overwrite_keeps_the_checks_and_force_overrides_both(capsys, results):
    assert run_cli(capsys, "export-gains", results, "--format", "json")[0] == 0
    alter(results, K=lambda k: 1.02 * k)  # now an altered design
    code, _, err = run_cli(capsys, "export-gains", results, "--format", "json", "--overwrite")
    assert code == 2 and "does not follow from the stored Riccati solution" in one_line_error(err)
    code, _, err = run_cli(capsys, "export-gains", results, "--format", "json", "--force")
    assert code == 0 and "written anyway (--force)" in err


def test_export_gains_out_folder(tmp_path, capsys, results):
    out = tmp_path / "firmware" / "v1"
    code, stdout, _ = run_cli(capsys, "export-gains", results, "--format", "c-header", "--out", out)
    assert code == 0 and f"wrote {out / 'gains.h'}" in stdout
    assert (out / "gains.h").is_file() and not (results / "gains.h").exists()
    code, _, err = run_cli(capsys, "export-gains", results, "--format", "c-header", "--out", out)
    assert code == 2 and f"--out: {out} already holds gains.h" in one_line_error(err)
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    code, _, err = run_cli(capsys, "export-gains", results, "--format", "json", "--out", blocker)
    assert code == 2 and f"--out: {blocker} exists and is not a directory" in one_line_error(err)
    result = export_checked_gains(results, "mat", out=tmp_path / "lib")
    assert [p.parent for p in result.paths] == [tmp_path / "lib"]


# -------------------------------------------------------------------------------- export-mpc
@pytest.fixture
def fake_mpc_results(tmp_path):
    """A results folder that says it is an expansion_mpc study (no MPC is rebuilt before the checks)."""
    folder = tmp_path / "expansion_mpc"
    folder.mkdir()
    ds = xr.Dataset({"x": ("t", np.zeros(2), {"units": "m"})}, attrs={"kind": "expansion_mpc"})
    write_dataset(ds, folder / "results.nc")
    return folder


def test_export_mpc_refuses_an_earlier_export_before_rebuilding(tmp_path, capsys, monkeypatch,
                                                                fake_mpc_results):
    rebuilt = []
    monkeypatch.setattr(export_mpc_module, "mpc_problem", lambda *a: rebuilt.append(1))
    out = tmp_path / "c"
    out.mkdir()
    (out / "manifest.json").write_text("{}")
    (out / "notes.txt").write_text("mine")
    code, stdout, err = run_cli(capsys, "export-mpc", fake_mpc_results, "--out", out)
    assert code == 2 and stdout == ""
    assert f"--out: {out} already holds manifest.json; nothing written (--force replaces it" in \
        one_line_error(err)
    assert (out / "manifest.json").read_text() == "{}" and not rebuilt
    # with --force the refusal is passed (the fake folder then fails for want of parameters)
    code, _, err = run_cli(capsys, "export-mpc", fake_mpc_results, "--out", out, "--force")
    assert code == 2 and "results.nc: attribute params_json: missing" in one_line_error(err)
    # a folder holding other files only is fine; an unusable --out is one line
    (out / "manifest.json").unlink()
    code, _, err = run_cli(capsys, "export-mpc", fake_mpc_results, "--out", out)
    assert "attribute params_json: missing" in one_line_error(err)
    code, _, err = run_cli(capsys, "export-mpc", fake_mpc_results, "--out", out / "notes.txt")
    assert code == 2 and "is not a directory" in one_line_error(err)
    assert set(MPC_FILES) == {"saddlectl_mpc.h", "saddlectl_mpc.c", "main.c", "Makefile", "manifest.json"}


# ------------------------------------------------------------------------ output faults (26.4)
def test_write_dataset_on_a_full_disk_keeps_the_earlier_file(tmp_path):
    """A real ENOSPC from the kernel (the temporary file is /dev/full), in a subprocess: no crash."""
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full")
    script = f"""
import os, numpy as np, xarray as xr
from saddlectl.errors import OutputError
from saddlectl.io.datasets import write_dataset
path = {str(tmp_path / "results.nc")!r}
write_dataset(xr.Dataset({{"x": ("t", np.arange(3.0), {{"units": "m"}})}}), path)
os.symlink("/dev/full", path + ".tmp")
try:
    write_dataset(xr.Dataset({{"x": ("t", np.arange(5000.0), {{"units": "m"}})}}), path)
except OutputError as exc:
    print(exc)
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120,
                          check=False)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""  # no HDF5 chatter
    assert done.stdout == f"cannot write {tmp_path / 'results.nc'} ({FULL}); nothing written\n"
    assert read_dataset(tmp_path / "results.nc")["x"].values.tolist() == [0.0, 1.0, 2.0]
    assert leftovers(tmp_path) == [] and Path("/dev/full").exists()


def test_write_files_writes_all_or_none(tmp_path, monkeypatch):
    (tmp_path / "a.txt").write_text("old")
    full_disk(monkeypatch, "b.txt.tmp")
    with pytest.raises(OutputError, match=rf"^--out: cannot write {tmp_path / 'b.txt'} \({FULL}\); "
                                          "nothing written$"):
        write_files(tmp_path, {"a.txt": "new", "b.txt": b"new"})
    assert (tmp_path / "a.txt").read_text() == "old" and not (tmp_path / "b.txt").exists()
    assert leftovers(tmp_path) == []
    monkeypatch.undo()
    assert write_files(tmp_path, {"a.txt": "new", "b.txt": b"new"}, option=None) == [
        tmp_path / "a.txt", tmp_path / "b.txt"]
    assert (tmp_path / "a.txt").read_text() == "new"


def test_full_disk_at_the_final_write_is_one_line_and_resumes(tmp_path, capsys, monkeypatch):
    folder = tmp_path / MAP.stem
    args = ["run", MAP, "--smoke", "--no-progress", "--out", tmp_path]
    full_disk(monkeypatch, "results.nc.tmp")
    code, _, err = run_cli(capsys, *args)
    records = len((folder / runner.CHECKPOINT_FILE).read_text().splitlines()) - 1
    assert code == 2 and records > 0
    assert one_line_error(err) == (
        f"saddlectl: error: --out: cannot write {folder / 'results.nc'} ({FULL}); the {records} "
        f"finished tasks stay in {folder / runner.CHECKPOINT_FILE}: free space and rerun with "
        "--resume\n")
    assert not (folder / "results.nc").exists() and leftovers(tmp_path) == []
    monkeypatch.undo()  # space freed
    computed = []
    original = maps.evaluate_column
    monkeypatch.setattr(maps, "evaluate_column", lambda item: computed.append(1) or original(item))
    code, _, err = run_cli(capsys, *args, "--resume")
    assert code == 0, err
    assert read_dataset(folder / "results.nc").attrs["resumed_tasks"] == records and not computed


def test_full_disk_while_the_checkpoint_is_appended(tmp_path, capsys, monkeypatch):
    folder = tmp_path / MAP.stem
    checkpoint = folder / runner.CHECKPOINT_FILE
    args = ["run", MAP, "--smoke", "--no-progress", "--out", tmp_path]
    full_disk(monkeypatch, runner.CHECKPOINT_FILE, after=2)  # the first record, two appends, then full
    code, _, err = run_cli(capsys, *args)
    assert code == 2
    assert one_line_error(err) == (
        f"saddlectl: error: --out: cannot record a finished task in {checkpoint} ({FULL}); the 3 "
        "tasks recorded before stay in it: free space and rerun with --resume\n")
    assert len(checkpoint.read_text().splitlines()) == 1 + 3
    monkeypatch.undo()
    code, _, err = run_cli(capsys, *args, "--resume")
    assert code == 0 and err == ""
    assert read_dataset(folder / "results.nc").attrs["resumed_tasks"] == 3


def test_a_results_folder_removed_during_the_run(tmp_path, capsys, monkeypatch):
    folder = tmp_path / MAP.stem
    original = maps.evaluate_column
    calls = []

    def removing(item):
        calls.append(1)
        if len(calls) == 3:
            shutil.rmtree(folder)
        return original(item)

    monkeypatch.setattr(maps, "evaluate_column", removing)
    code, _, err = run_cli(capsys, "run", MAP, "--smoke", "--no-progress", "--out", tmp_path)
    assert code == 2 and one_line_error(err) == (
        f"saddlectl: error: --out: {folder} was removed during the run (cannot record a finished "
        f"task in {runner.CHECKPOINT_FILE}); nothing is kept: rerun the study\n")
    assert not folder.exists()  # not silently made again

    # the folder goes between the computation and the final write
    prepared = runner.prepare(QUICK, smoke=True)
    compute = prepared.kind.compute

    def compute_and_remove(model, params, ctx):
        ds = compute(model, params, ctx)
        shutil.rmtree(tmp_path / "quickstart")
        return ds

    prepared = dataclasses.replace(prepared, kind=dataclasses.replace(prepared.kind,
                                                                      compute=compute_and_remove))
    with pytest.raises(OutputError, match=rf"^--out: {tmp_path / 'quickstart'} was removed during "
                                          "the run; nothing is kept: rerun the study$"):
        runner.run(prepared, tmp_path, show_progress=False)


# ----------------------------------------------------- a run without --resume after an interruption
def test_an_interrupted_run_is_kept_until_resume_or_overwrite(tmp_path, capsys, monkeypatch):
    folder = tmp_path / MAP.stem
    checkpoint = folder / runner.CHECKPOINT_FILE
    args = ["run", MAP, "--smoke", "--no-progress", "--out", tmp_path]
    original = maps.evaluate_column
    calls = []

    def interrupted_after(n):
        def task(item):
            if len(calls) == n:
                raise KeyboardInterrupt
            calls.append(item.x_value)
            return original(item)
        return task

    monkeypatch.setattr(maps, "evaluate_column", interrupted_after(2))
    assert run_cli(capsys, *args)[0] == 130
    before = checkpoint.read_bytes()
    assert len(before.splitlines()) == 3  # the header and two tasks

    calls.clear()
    code, out, err = run_cli(capsys, *args)  # neither --resume nor --overwrite: refused
    assert code == 2 and out == "" and not calls
    assert one_line_error(err) == (
        f"saddlectl: error: --out: {folder} holds the checkpoint of an interrupted run (2 finished "
        f"tasks in {runner.CHECKPOINT_FILE}); rerun with --resume to reuse them, with --overwrite "
        "to start again, or choose another --out\n")
    assert checkpoint.read_bytes() == before

    # --overwrite keeps the earlier checkpoint until its own first task is recorded
    monkeypatch.setattr(maps, "evaluate_column", interrupted_after(0))
    assert run_cli(capsys, *args, "--overwrite")[0] == 130
    assert checkpoint.read_bytes() == before
    monkeypatch.setattr(maps, "evaluate_column", original)
    assert run_cli(capsys, *args, "--overwrite", "--set", "params.x.num=3")[0] == 0
    lines = checkpoint.read_text().splitlines()
    assert sum('"key": "map/' in line for line in lines) == 3  # this run's columns only
    assert read_dataset(folder / "results.nc").attrs["resumed_tasks"] == 0


def test_overwrite_removes_the_checkpoint_of_an_earlier_run(tmp_path, capsys):
    folder = tmp_path / "quickstart"
    folder.mkdir()
    (folder / runner.CHECKPOINT_FILE).write_text('{"fingerprint": "0123456789abcdef", "version": 2}\n')
    code, _, err = quick(capsys, tmp_path)
    assert code == 2 and "holds the checkpoint of an interrupted run (its finished tasks in" in \
        one_line_error(err)
    assert quick(capsys, tmp_path, "--overwrite")[0] == 0
    # the stale checkpoint is gone: the one there is this run's
    assert "0123456789abcdef" not in (folder / runner.CHECKPOINT_FILE).read_text()


# ------------------------------------------------------------------ exports on unusable targets
def test_export_gains_on_a_full_disk_keeps_the_earlier_export(capsys, monkeypatch, results):
    assert run_cli(capsys, "export-gains", results, "--format", "json")[0] == 0
    before = (results / "gains.json").read_bytes()
    full_disk(monkeypatch, "gains.json.tmp")
    code, out, err = run_cli(capsys, "export-gains", results, "--format", "json", "--overwrite")
    assert code == 2 and out == ""
    assert one_line_error(err) == (f"saddlectl: error: --out: cannot write {results / 'gains.json'} "
                                   f"({FULL}); nothing written\n")
    assert (results / "gains.json").read_bytes() == before and leftovers(results) == []
    monkeypatch.undo()
    full_disk(monkeypatch, "gains_fixed_point.json.tmp")  # the second file: the first is not replaced
    code, _, err = run_cli(capsys, "export-gains", results, "--format", "json", "--overwrite",
                           "--fixed-point", "Q3.28")
    assert code == 2 and "gains_fixed_point.json (No space left" in one_line_error(err)
    assert (results / "gains.json").read_bytes() == before and leftovers(results) == []


def test_export_targets_are_checked_before_the_design(tmp_path, capsys, monkeypatch, results):
    checked = []
    read = design_dataset.design_from_dataset
    monkeypatch.setattr(design_dataset, "design_from_dataset",
                        lambda *a, **k: checked.append(1) or read(*a, **k))
    if Path("/proc").is_dir():
        code, _, err = run_cli(capsys, "export-gains", results, "--format", "json", "--out",
                               "/proc/saddlectl-export")
        assert code == 2 and "--out: cannot create /proc/saddlectl-export (" in one_line_error(err)

    def read_only(self, data):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(Path, "write_bytes", read_only)  # the write probe (root writes anywhere)
    code, _, err = run_cli(capsys, "export-gains", results, "--format", "npz", "--out", tmp_path / "ro")
    assert code == 2 and one_line_error(err) == (
        f"saddlectl: error: --out: cannot write to {tmp_path / 'ro'} (Read-only file system)\n")
    assert not checked


def test_edited_design_attributes_are_one_line(capsys, results):
    import h5py

    nc = results / "results.nc"
    with h5py.File(nc, "r+") as f:
        f.attrs["design_omega_rad_s"] = "fast"
    code, _, err = run_cli(capsys, "export-gains", results, "--format", "json")
    assert code == 2 and one_line_error(err) == (
        f"saddlectl: error: {nc}: attribute design_omega_rad_s: got 'fast', expected a number\n")
    with h5py.File(nc, "r+") as f:
        del f.attrs["design_omega_rad_s"]
    code, _, err = run_cli(capsys, "export-gains", results, "--format", "json")
    assert code == 2 and f"{nc}: attribute design_omega_rad_s: missing" in one_line_error(err)
    assert not (results / "gains.json").exists()


def test_init_on_a_full_disk_writes_nothing(tmp_path, capsys, monkeypatch):
    full_disk(monkeypatch, "my_study.yaml.tmp")  # the last file init writes
    code, out, err = run_cli(capsys, "init", tmp_path / "proj")
    assert code == 2 and out == ""
    assert one_line_error(err) == (f"saddlectl: error: init: cannot write "
                                   f"{tmp_path / 'proj' / 'studies' / 'my_study.yaml'} ({FULL}); "
                                   "nothing written\n")
    assert list((tmp_path / "proj").iterdir()) == []
    monkeypatch.undo()
    assert run_cli(capsys, "init", tmp_path / "proj")[0] == 0  # the folder is still new and empty
