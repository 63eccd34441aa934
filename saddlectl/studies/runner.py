"""Study files: validation and running (the only place, with the CLI, that reads and writes files)."""

from __future__ import annotations

import contextlib
import json
import logging
import os
import re
import shutil
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from filelock import FileLock, Timeout
from pydantic import BaseModel, ConfigDict, Field, field_validator

from saddlectl.config.loading import (
    apply_overrides,
    apply_setup_overrides,
    check_finite,
    parse_yaml,
    read_text,
    read_yaml,
    resolve_table_paths,
    validate,
)
from saddlectl.config.schema import Setup
from saddlectl.errors import ConfigError, ConfigWarning, OutputError, show_value
from saddlectl.io.datasets import write_dataset
from saddlectl.io.jsonable import to_jsonable
from saddlectl.io.output_folder import TMP_SUFFIX, os_reason, writable_folder
from saddlectl.io.run_record import provenance
from saddlectl.model import TrapModel
from saddlectl.studies.executors import Checkpoint, ExecutorSpec, fingerprint, make_executor
from saddlectl.studies.figures import save_figures
from saddlectl.studies.registry import StudyContext, StudyKind, get_kind

logger = logging.getLogger(__name__)

STUDY_KEYS = {"name", "kind", "description", "model", "set", "seed", "params", "smoke", "executor"}

#: a study name, the folder ``<out>/<name>/`` of its results: no path separator, not ``.`` or ``..``
#: (nor any name starting with a dot or a dash), at most 100 characters
STUDY_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,99}")


class Study(BaseModel):
    """A study file: which setup, which kind, its parameters and the smoke-mode shrink."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    name: str = Field(description="results go to DIR/<name>/: letters, digits, '_', '.', '-', "
                      "starting with a letter, digit or '_'")
    kind: str
    description: str = ""
    model: str = Field(description="setup YAML, relative to the study file")
    set: dict[str, Any] = Field(default_factory=dict, description="setup overrides (dotted keys)")
    seed: int = Field(default=0, ge=0)
    params: dict[str, Any] = Field(default_factory=dict)
    smoke: dict[str, Any] = Field(default_factory=dict, description="params overrides for --smoke")
    executor: ExecutorSpec | None = Field(
        default=None, description="where batched tasks run: local process pool (default), serial, dask")

    @field_validator("name")
    @classmethod
    def _folder_name(cls, name: str) -> str:
        if STUDY_NAME.fullmatch(name) is None:
            raise ValueError(f"got {show_value(name)}, expected a folder name of letters, digits, '_', "
                             "'.' and '-' that starts with a letter, a digit or '_' (at most 100 "
                             "characters; the results go to <out>/<name>/)")
        return name


@dataclass(frozen=True)
class PreparedStudy:
    """A validated study with its setup, kind and parameters, ready to run."""

    study: Study
    kind: StudyKind
    params: BaseModel
    setup: Setup
    text: str
    setup_text: str
    smoke: bool
    folder: Path | None = None  # of the study file


def split_overrides(overrides: Mapping[str, Any] | None) -> tuple[dict, dict]:
    """Split CLI ``--set`` items into study overrides (``params.*``, top-level study keys) and setup ones."""
    study, setup = {}, {}
    for key, value in (overrides or {}).items():
        (study if key.split(".")[0] in STUDY_KEYS else setup)[key] = value
    return study, setup


def prepare(path: str | Path, overrides: Mapping[str, Any] | None = None,
            smoke: bool = False) -> PreparedStudy:
    """Read and validate a study file and its setup (no computation).

    Raises
    ------
    ConfigError
        One line naming the file, the key path, the bad value and what was expected.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: study file not found")
    text = read_text(path)
    study_over, setup_over = split_overrides(overrides)
    # --set params.* applies after the smoke block: the command line wins
    param_over = {k: v for k, v in study_over.items() if k.startswith("params.")}
    study_over = {k: v for k, v in study_over.items() if not k.startswith("params.")}
    raw = apply_overrides(parse_yaml(text, str(path)), study_over, source="--set")
    try:
        study = validate(Study, raw)
        kind = get_kind(study.kind)
        merged = {"params": {**study.params, **(study.smoke if smoke else {})}}
        params_raw = apply_overrides(merged, param_over, source="--set")["params"]
        params = validate(kind.params_model, params_raw, prefix="params.")
        check_finite(params.model_dump(), prefix="params.")
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    model_path = (path.parent / study.model).resolve()
    resolved = apply_setup_overrides(resolve_table_paths(read_yaml(model_path), model_path.parent),
                                     {**study.set, **setup_over})
    setup_data = resolved.data
    try:
        setup = validate(Setup, setup_data)
    except ConfigError as exc:
        raise ConfigError(f"{model_path}: {exc}") from None
    kind.check_setup(params, setup_data, TrapModel(setup), params_where=str(path),
                     setup_where=str(model_path))
    for note in resolved.notes:  # what the overrides made follow, once the study is valid
        warnings.warn(note, ConfigWarning, stacklevel=2)
    return PreparedStudy(study, kind, params, setup, text,
                         yaml.safe_dump(setup_data, sort_keys=False), smoke, path.resolve().parent)


CHECKPOINT_FILE = "checkpoint.jsonl"


#: files whose presence marks a results folder holding the results of a finished run
FINISHED_FILES = ("results.nc", "summary.json")


def run(prepared: PreparedStudy, out_dir: str | Path = "results", show_progress: bool = True,
        *, resume: bool = False, overwrite: bool = False, scheduler: str | None = None,
        workers: int | None = None) -> Path:
    """Compute a prepared study and write ``results.nc``, ``summary.json`` and figures.

    A folder that already holds finished results (``results.nc`` or ``summary.json``), or the
    checkpoint of an interrupted run, is refused before anything is computed, unless ``overwrite``
    or ``resume``; even then the earlier results are replaced only once the new ones are all
    written (they are written into a staging folder first), and an earlier checkpoint only when
    this run records its first task.

    Parameters
    ----------
    prepared : PreparedStudy
    out_dir : str or Path
        Results directory; the study writes to ``out_dir/<study name>/``.
    show_progress : bool
        Draw progress bars.
    resume : bool
        Reuse the tasks finished by an earlier, interrupted run of the same study (same parameters,
        setup, seed and smoke mode) from ``<folder>/checkpoint.jsonl`` (a record that is damaged
        or was edited is recomputed, with one warning); without it the checkpoint starts empty.
        The results of that run are replaced when the new ones are complete.
    overwrite : bool
        Replace the results, or the checkpoint, of an earlier run in the folder (when the new ones
        are complete, or at this run's first recorded task); without it (and without ``resume``)
        such a folder is refused.
    scheduler : str, optional
        Address of a Dask scheduler for batched tasks (overrides the study's ``executor``).
    workers : int, optional
        Size of the local process pool (1: in-process).

    Returns
    -------
    Path
        The results folder ``out_dir/<study name>/``. A study whose batched tasks failed (some or
        all) returns too, with what succeeded written: its summary counts them (``tasks_failed``
        of ``tasks_total``, :func:`failed_tasks_line`) and ``results.nc`` holds ``task_status``
        per task (the CLI exits 1).

    Raises
    ------
    ConfigError
        An unusable ``out_dir`` (not writable, in use by another run, holding finished results or
        the checkpoint of an interrupted run without ``overwrite`` or ``resume``), before anything
        is computed.
    OutputError
        A file cannot be written during the run (a full disk, the folder removed): one line naming
        the path, the reason and, when finished tasks are kept in the checkpoint, how to resume.
    """
    # smoke runs are seconds long: a process pool would cost more than it saves (unless asked for)
    default = "serial" if prepared.smoke and workers is None else "local"
    folder = study_folder(out_dir, prepared.study.name)
    # the executor first: an unreachable scheduler leaves no results folder behind
    executor = make_executor(prepared.study.executor, scheduler=scheduler, workers=workers,
                             default=default)
    try:
        with results_folder(folder) as folder:
            if not (overwrite or resume):
                refuse_finished(folder)
                refuse_interrupted(folder)
            logger.info("running study %s (kind %s%s) with %s into %s", prepared.study.name,
                        prepared.kind.name, ", smoke" if prepared.smoke else "",
                        executor.describe(), folder)
            ds, checkpoint, ctx = _compute(prepared, folder, executor, show_progress, resume)
            if checkpoint.loaded:
                logger.info("reused %d tasks of the interrupted run", checkpoint.loaded)
            ds.attrs.update(provenance(prepared.text, prepared.setup_text, prepared.study.seed,
                                       prepared.smoke, prepared.kind.name))
            ds.attrs["params_json"] = prepared.params.model_dump_json()  # after smoke and --set
            ds.attrs["executor"] = executor.describe()
            ds.attrs["resumed_tasks"] = int(checkpoint.loaded)
            ds, tasks = _with_task_status(ds, ctx)
            with _writing(folder, checkpoint), _staged(folder) as staging:
                write_dataset(ds, staging / "results.nc")
                summary = {"study": prepared.study.name, "kind": prepared.kind.name,
                           "smoke": prepared.smoke, **integrator_step(prepared.params),
                           **prepared.kind.summarize(ds), **tasks}
                (staging / "summary.json").write_text(json.dumps(to_jsonable(summary), indent=2)
                                                      + "\n")
                for name, write in ctx.exports:
                    write(staging / name)
                figures = save_figures(prepared.kind.plot(ds), staging)
            checkpoint.discard_previous()  # an earlier run's, whose results were just replaced
            logger.info("wrote %s: results.nc, summary.json%s", folder,
                        "".join(f", {name}" for name in [*(n for n, _ in ctx.exports),
                                                          *(p.name for p in figures)]))
    finally:
        executor.close()  # idempotent (after an abort too)
    return folder


def _with_task_status(ds, ctx: StudyContext):
    """``ds`` with the status of each batched task (``task_status``, ``task_error``, attributes
    ``tasks_total``, ``tasks_failed``) and the summary entries of the tasks (none without tasks)."""
    tasks_ds, tasks = ctx.task_outcome()
    if not tasks:
        return ds, tasks
    ds = ds.assign(tasks_ds.data_vars)
    ds.attrs.update({"tasks_total": tasks["tasks_total"], "tasks_failed": tasks["tasks_failed"]})
    if tasks["tasks_failed"]:
        logger.info("%s", failed_tasks_line(tasks))
    return ds, tasks


def integrator_step(params) -> dict[str, Any]:
    """``{"dt_s": step}`` of a study whose parameters set the simulator's step (``dt_s`` in its
    parameters or in one of their groups, e.g. ``monte_carlo``), else ``{}``; a kind's own summary
    entry ``dt_s`` (e.g. the step per point) replaces it."""
    groups = [params, *(value for value in vars(params).values() if isinstance(value, BaseModel))]
    for group in groups:
        if isinstance(group, BaseModel) and "dt_s" in type(group).model_fields:
            return {"dt_s": group.dt_s}
    return {}


def failed_tasks_line(summary: Mapping[str, Any]) -> str | None:
    """``"N of M tasks failed (first: key: Type: message)"`` from a study's summary, or None when
    every task finished (or the study has no batched tasks)."""
    if not summary.get("tasks_failed"):
        return None
    return (f"{summary['tasks_failed']} of {summary['tasks_total']} tasks failed "
            f"(first: {summary['first_task_failure']})")


def study_folder(out_dir: str | Path, name: str) -> Path:
    """The results folder ``out_dir/name`` of a study, refused unless it lies directly inside ``out_dir``.

    Raises
    ------
    ConfigError
        A name that would leave ``out_dir`` (the schema refuses such names already; this holds for a
        :class:`PreparedStudy` built by hand too).
    """
    folder = Path(out_dir) / name
    if Path(os.path.abspath(folder)).parent != Path(os.path.abspath(out_dir)):
        raise ConfigError(f"name: got {show_value(name)}, expected a folder name inside --out "
                          f"{out_dir} (the results would go to {os.path.abspath(folder)})")
    return folder


def _compute(prepared: PreparedStudy, folder: Path, executor, show_progress: bool, resume: bool):
    """Run the kind's computation with the checkpoint of ``folder``; abort the workers on failure."""
    try:
        params_json = prepared.params.model_dump(mode="json")
        key = fingerprint(prepared.kind.name, params_json, prepared.setup.model_dump(mode="json"),
                          prepared.study.seed, prepared.smoke)
        checkpoint = Checkpoint(folder / CHECKPOINT_FILE, key, resume=resume)
        ctx = StudyContext(seed=prepared.study.seed, show_progress=show_progress,
                           executor=executor, checkpoint=checkpoint, study_dir=prepared.folder)
        ds = prepared.kind.compute(TrapModel(prepared.setup), prepared.params, ctx)
    except BaseException:
        executor.abort()
        raise
    executor.close()
    return ds, checkpoint, ctx


def refuse_finished(folder: Path) -> None:
    """Refuse a results folder that holds the results of a finished run (``results.nc`` or ``summary.json``).

    Raises
    ------
    ConfigError
        One line naming the folder, the file found and the flags that allow the run.
    """
    found = next((name for name in FINISHED_FILES if (folder / name).is_file()), None)
    if found is not None:
        raise ConfigError(f"--out: {folder} already holds the results of a finished run ({found}); "
                          "rerun with --overwrite to replace them, with --resume to reuse its "
                          "finished tasks, or choose another --out")


def refuse_interrupted(folder: Path) -> None:
    """Refuse a results folder that holds the checkpoint of an interrupted run (its finished tasks).

    Raises
    ------
    ConfigError
        One line naming the folder, how many tasks the checkpoint holds and the flags that allow
        the run (``--resume`` reuses them, ``--overwrite`` starts again).
    """
    path = folder / CHECKPOINT_FILE
    if not path.is_file():
        return
    try:
        with path.open("rb") as fh:
            n = max(sum(1 for line in fh if line.strip()) - 1, 0)  # lines after the header
    except OSError:
        n = 0
    tasks = f"{n} finished task{'s' if n != 1 else ''}" if n else "its finished tasks"
    raise ConfigError(f"--out: {folder} holds the checkpoint of an interrupted run ({tasks} in "
                      f"{CHECKPOINT_FILE}); rerun with --resume to reuse them, with --overwrite to "
                      "start again, or choose another --out")


LOCK_FILE = ".saddlectl.lock"
#: the pid of the run holding the lock (a file of its own: taking a lock may truncate the lock file)
OWNER_FILE = ".saddlectl.owner"
#: the folder inside a results folder that the new results are written to before they replace the old
STAGING_DIR = ".saddlectl-staging"


@contextlib.contextmanager
def results_folder(folder: Path) -> Iterator[Path]:
    """Create ``folder``, check that it is writable and hold its lock while a run writes to it.

    The lock (a :class:`filelock.FileLock` on ``<folder>/.saddlectl.lock``, taken without waiting)
    is released when the run ends, however it ends (the operating system releases it when the
    process dies); ``<folder>/.saddlectl.owner`` names the pid of the run holding it.

    Raises
    ------
    ConfigError
        One line naming ``--out``, the path and the reason: not a directory, not writable, or in use
        by another run.
    """
    folder = writable_folder(folder, option="--out")
    lock = FileLock(str(folder / LOCK_FILE), timeout=0)
    try:
        lock.acquire()
    except Timeout:
        try:
            owner = (folder / OWNER_FILE).read_text().strip() or "unknown"
        except OSError:
            owner = "unknown"
        raise ConfigError(f"--out: {folder} is in use by another run (pid {owner}); wait for it "
                          "to finish or choose another --out") from None
    except OSError as exc:
        raise ConfigError(f"--out: cannot lock {folder} ({exc.strerror})") from None
    try:
        try:
            (folder / OWNER_FILE).write_text(str(os.getpid()))
        except OSError as exc:
            raise ConfigError(f"--out: cannot write to {folder} ({os_reason(exc)})") from None
        yield folder
    finally:
        lock.release()


@contextlib.contextmanager
def _staged(folder: Path) -> Iterator[Path]:
    """A staging folder inside ``folder`` whose files replace those of ``folder`` once all are written.

    Earlier results in ``folder`` stay whole until the new ones are complete; if writing fails the
    staging folder is removed and ``folder`` keeps what it had.
    """
    staging = folder / STAGING_DIR
    shutil.rmtree(staging, ignore_errors=True)  # left by a run that died while writing
    staging.mkdir()
    try:
        yield staging
        _move_into(staging, folder)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _move_into(source: Path, target: Path) -> None:
    """Move every entry of ``source`` into ``target``, replacing files of the same name."""
    for entry in sorted(source.iterdir()):
        destination = target / entry.name
        if entry.is_dir() and destination.is_dir():
            _move_into(entry, destination)
        else:
            os.replace(entry, destination)


@contextlib.contextmanager
def _writing(folder: Path, checkpoint: Checkpoint) -> Iterator[None]:
    """Turn a failure to write the results into one line: the file, the reason, what is kept."""
    try:
        yield
    except (OutputError, OSError) as exc:
        if not folder.is_dir():
            raise OutputError(f"--out: {folder} was removed during the run; nothing is kept: rerun "
                              "the study", path=folder) from None
        path = exc.path if isinstance(exc, OutputError) else exc.filename
        reason = exc.reason if isinstance(exc, OutputError) else os_reason(exc)
        name = Path(path).name.removesuffix(TMP_SUFFIX) if path else ""
        target = folder / name if name and name != STAGING_DIR else folder
        kept = (f"the {checkpoint.recorded} finished tasks stay in {checkpoint.path}: free space "
                "and rerun with --resume" if checkpoint.recorded else "free space and rerun")
        raise OutputError(f"--out: cannot write {target} ({reason}); {kept}",
                          path=target, reason=reason) from None
