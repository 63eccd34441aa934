"""Registry of study kinds: each kind validates its parameters, computes a dataset, summarises and plots.

A kind is pure below the runner: ``compute`` gets a :class:`~saddlectl.model.TrapModel`, validated
parameters and a :class:`StudyContext`, and returns an :class:`xarray.Dataset`; ``summarize`` and
``plot`` work from that dataset only: ``plot(ds)`` builds the kind's figures and returns them as
``{file stem: matplotlib.figure.Figure}`` without writing (the runner saves them as
``<stem>.png``; :mod:`saddlectl.studies.figures`). New kinds register themselves with
:func:`register` and the runner never changes.
"""

from __future__ import annotations

import enum
import importlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr
from pydantic import BaseModel
from tqdm.auto import tqdm

from saddlectl.errors import ConfigError, show_value
from saddlectl.studies.figures import Figures

__all__ = ["BUILTIN_KINDS", "StudyContext", "StudyKind", "TaskStatus", "get_kind", "kinds", "register"]


class TaskStatus(enum.Enum):
    """Outcome of one batched task of a study, stored by its value in the ``task_status`` variable.

    ``ok``: the task returned a result (now, or in the interrupted run that ``--resume`` continues);
    ``failed``: the task raised (its one-line error is in ``task_error``; ``--resume`` retries it).
    """

    OK = "ok"
    FAILED = "failed"


@dataclass
class StudyContext:
    """What a study kind may use besides the model and its parameters.

    Attributes
    ----------
    seed : int
        Root seed of the study; spawn children with :meth:`seed_sequence`.
    show_progress : bool
        Draw progress bars (on stderr).
    executor : Executor, optional
        Where batched tasks run (:mod:`saddlectl.studies.executors`); default in-process.
    checkpoint : Checkpoint, optional
        Finished tasks of this run (and of the interrupted run it resumes).
    exports : list of (str, callable)
        Files the kind asks the runner to write into the results folder after the dataset:
        ``(file name, write(path))`` pairs added by :meth:`export` (a kind never writes itself).
    task_errors : dict of str to str or None
        Every task run through :meth:`map`, by key: None if it finished, its one-line error if it
        raised (see :meth:`task_outcome`).
    study_dir : Path, optional
        Folder of the study file: relative data paths in a kind's parameters resolve against it.
    """

    seed: int = 0
    show_progress: bool = True
    executor: Any = None
    checkpoint: Any = None
    exports: list[tuple[str, Callable[[Path], Any]]] = field(default_factory=list)
    task_errors: dict[str, str | None] = field(default_factory=dict)
    study_dir: Path | None = None

    def export(self, name: str, write: Callable[[Path], Any]) -> None:
        """Ask the runner to call ``write(<results folder>/name)`` once the results are written."""
        self.exports.append((name, write))

    def seed_sequence(self) -> np.random.SeedSequence:
        """The study's root :class:`numpy.random.SeedSequence`."""
        return np.random.SeedSequence(self.seed)

    def progress(self, iterable: Iterable, desc: str, total: int | None = None):
        """Wrap ``iterable`` in a progress bar (disabled when ``show_progress`` is False)."""
        return tqdm(iterable, desc=desc, total=total, disable=not self.show_progress, leave=False)

    def map(self, fn: Callable[[Any], Any], tasks: dict[str, Any], desc: str = "tasks", *,
            executor: Any = None, chunk_size: int = 1) -> dict[str, Any]:
        """Run ``fn(item)`` for every ``key: item`` through the executor and the checkpoint.

        Every sweep and ensemble of a kind goes through here. An ``item`` is the task's typed
        payload: an instance of a frozen dataclass that carries everything the task needs, its
        seed included (:func:`saddlectl.studies.executors.check_payloads`). ``fn`` returns a JSON-able value
        (lists, numbers, strings, arrays: the checkpoint records it losslessly).

        See :func:`saddlectl.studies.executors.run_tasks`: keys must be stable across runs (they
        index the checkpoint); finished tasks are recorded as they complete and skipped on resume;
        a task that raised gives a :class:`~saddlectl.studies.executors.TaskFailure` (and is
        recorded in :attr:`task_errors`: the run ends with the count of failed tasks).
        ``executor`` overrides the study's for these tasks (e.g. in-process); ``chunk_size``
        tasks travel to a worker together (the results do not depend on it, nor on the executor).

        Raises
        ------
        TypeError
            A payload that is not a frozen dataclass instance.
        """
        from saddlectl.studies.executors import TaskFailure, check_payloads, run_tasks

        check_payloads(tasks)
        results = run_tasks(fn, tasks, executor=executor or self.executor,
                            checkpoint=self.checkpoint, progress=self.progress, desc=desc,
                            chunk_size=chunk_size)
        for key, value in results.items():
            self.task_errors[key] = value.message if isinstance(value, TaskFailure) else None
        return results

    def task_outcome(self) -> tuple[xr.Dataset, dict[str, Any]]:
        """The per-task status of every task run through :meth:`map`: as dataset variables
        (``task_status``: :class:`TaskStatus` values, ``task_error``: the one-line error or "",
        along the dimension ``task`` of the task keys; none without tasks) and as summary entries
        (``tasks_total``, ``tasks_failed``, ``first_task_failure``: ``"key: Type: message"``)."""
        if not self.task_errors:
            return xr.Dataset(), {}
        keys = list(self.task_errors)
        errors = [self.task_errors[k] for k in keys]
        status = [(TaskStatus.OK if e is None else TaskStatus.FAILED).value for e in errors]
        failed = [f"{k}: {e}" for k, e in zip(keys, errors, strict=True) if e is not None]
        ds = xr.Dataset(
            {"task_status": (("task",), np.array(status, dtype=str), {
                "units": "1", "long_name": "outcome of each batched task",
                "flag_meanings": " ".join(s.value for s in TaskStatus),
                "enumeration": "saddlectl.studies.registry.TaskStatus"}),
             "task_error": (("task",), np.array([e or "" for e in errors], dtype=str), {
                 "units": "1", "long_name": "one-line error of a failed task"})},
            coords={"task": ("task", np.array(keys, dtype=str), {"units": "1"})})
        summary = {"tasks_total": len(keys), "tasks_failed": len(failed),
                   "first_task_failure": failed[0] if failed else None}
        return ds, summary


@dataclass(frozen=True)
class StudyKind:
    """One kind of study.

    ``plot(ds)`` returns the kind's figures as ``{file stem: Figure}`` (built with
    :func:`saddlectl.studies.figures.new_figure`, never written by the kind).
    """

    name: str
    description: str
    params_model: type[BaseModel]
    compute: Callable[[Any, Any, StudyContext], xr.Dataset]
    summarize: Callable[[xr.Dataset], dict[str, Any]]
    plot: Callable[[xr.Dataset], Figures]
    #: the kind works in units of Omega_c: the setup must have a saddle (checked by ``validate``)
    needs_saddle: bool = True
    #: ``check(params, setup_data)``: what the parameter schema alone cannot see (grid values
    #: against the setup schema...); raises ConfigError naming the ``params.`` key
    check: Callable[[Any, dict[str, Any]], None] | None = None

    def check_setup(self, params: Any, setup_data: dict[str, Any], model: Any, *, params_where: str,
                    setup_where: str) -> None:
        """What ``validate`` checks beyond the two schemas: :attr:`check` (the parameters against the
        setup) and, for a kind in units of Omega_c, that the setup has a saddle.

        Parameters
        ----------
        params : pydantic.BaseModel
            The validated parameters.
        setup_data : dict
            The setup as validated (overrides applied).
        model : saddlectl.model.TrapModel
            The model of that setup.
        params_where, setup_where : str
            What the one-line message names first for a refusal of the parameters or of the setup
            (a file, or a file and its attribute).

        Raises
        ------
        ConfigError
            ``"<where>: <reason>"``.
        """
        try:
            if self.check is not None:
                self.check(params, setup_data)
        except ConfigError as exc:
            raise ConfigError(f"{params_where}: {exc}") from None
        if self.needs_saddle:
            try:
                model.require_saddle()
            except ConfigError as exc:
                raise ConfigError(f"{setup_where}: {exc}") from None


_KINDS: dict[str, StudyKind] = {}


def register(kind: StudyKind) -> StudyKind:
    """Add a study kind to the registry (its name must be new)."""
    if kind.name in _KINDS:
        raise ValueError(f"study kind {kind.name!r} is already registered")
    _KINDS[kind.name] = kind
    return kind


#: built-in study kind -> the module of ``saddlectl.studies.kinds`` that registers it (imported
#: by :func:`get_kind` only for the kind asked for)
BUILTIN_KINDS = {
    "calibration": "calibration",
    "expansion_mpc": "expansion", "expansion_ramp": "expansion", "expansion_switching": "expansion",
    "field": "field", "force_sensitivity": "force_sensitivity", "ground_state": "ground_state",
    "lens_vs_paraxial": "lens_vs_paraxial", "lqg": "lqg", "lqg_compare": "lqg_compare",
    "lqg_delay": "lqg_delay",
    "noise_tolerance": "noise_tolerance", "psd": "psd", "quantum_expansion": "quantum_expansion",
    "radius_vs_omega": "radius_vs_omega", "recovery": "recovery", "stability": "stability",
    "stability_map": "stability_map", "step_convergence": "step_convergence",
    "trajectories": "trajectories",
}


def get_kind(name: str) -> StudyKind:
    """Look up a study kind; unknown names raise :class:`ConfigError` listing the known ones.

    A built-in kind's module is imported on first use (see :data:`BUILTIN_KINDS`), not the others.
    """
    if name not in _KINDS and name in BUILTIN_KINDS:
        importlib.import_module(f"saddlectl.studies.kinds.{BUILTIN_KINDS[name]}")
    try:
        return _KINDS[name]
    except KeyError:
        raise ConfigError(f"kind: unknown study kind {show_value(name)}, expected one of "
                          f"{', '.join(sorted({*BUILTIN_KINDS, *_KINDS}))}") from None


def kinds() -> dict[str, StudyKind]:
    """All registered study kinds (imports every built-in one)."""
    for module in sorted(set(BUILTIN_KINDS.values())):
        importlib.import_module(f"saddlectl.studies.kinds.{module}")
    return dict(_KINDS)
