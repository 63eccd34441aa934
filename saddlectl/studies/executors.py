"""Executors for batched work (stability maps, Monte Carlo ensembles) and the checkpoint of finished tasks.

One interface, three back ends:

* :class:`SerialExecutor` -- in this process, one task after the other;
* :class:`LocalPoolExecutor` -- a pool of local worker processes (``concurrent.futures``,
  ``forkserver`` start method; embedded, no services);
* :class:`DaskExecutor` -- the workers of a running Dask distributed scheduler
  (``saddlectl run ... --scheduler tcp://host:8786`` or ``executor: {kind: dask, address: ...}`` in the
  study file).

A task is ``fn(item)`` with a picklable, importable ``fn`` and a picklable ``item`` (a typed
payload: an instance of a frozen dataclass, :func:`check_payloads`) that carries everything the
task needs, its seed included (spawned per point from the study's
:class:`numpy.random.SeedSequence`), so the results do not depend on the executor or the number of
workers. :func:`run_tasks` submits the tasks that are not yet in the :class:`Checkpoint`, records
each result as soon as it arrives (one JSON line with its checksum, flushed and synced), and
returns all results (tasks travel in chunks of ``chunk_size``, which changes nothing in the
results); a task that raises becomes a :class:`TaskFailure` (not recorded, so
``--resume`` retries it) instead of aborting the batch, except a
:class:`~saddlectl.errors.ConfigError` (bad input), which stops the batch and is raised unchanged
(the CLI's one-line error, exit 2).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import multiprocessing
import os
import re
import warnings
from collections.abc import Callable, Generator, Iterable, Iterator, Mapping
from concurrent import futures
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from saddlectl.errors import ConfigError, ConfigWarning, OutputError, show_value
from saddlectl.io.jsonable import dumps_lossless, loads_lossless
from saddlectl.io.output_folder import append_synced, os_reason, write_atomic

logger = logging.getLogger(__name__)

__all__ = [
    "Checkpoint",
    "DaskExecutor",
    "Executor",
    "ExecutorSpec",
    "LocalPoolExecutor",
    "SerialExecutor",
    "TaskFailure",
    "check_payloads",
    "check_scheduler_address",
    "fingerprint",
    "make_executor",
    "run_tasks",
]

#: version of the checkpoint file (2: every record carries a checksum)
CHECKPOINT_VERSION = 2
#: version of the fingerprint of a run (the same parameters give the same fingerprint across
#: checkpoint versions, so an older file is recognised as the same study's)
FINGERPRINT_VERSION = 1
DASK_TIMEOUT_S = 20.0  # connection timeout to a Dask scheduler [s]


class ExecutorSpec(BaseModel):
    """The ``executor:`` section of a study file.

    ``kind: local`` (default) runs a process pool of ``workers`` processes (default: the number of
    CPUs, at most the number of tasks; ``workers: 1`` runs in-process); ``kind: serial`` runs
    in-process; ``kind: dask`` sends the tasks to the Dask scheduler at ``address``.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)
    kind: Literal["serial", "local", "dask"] = "local"
    workers: int | None = Field(default=None, ge=1, le=1024, description="local pool size")
    address: str | None = Field(default=None, description="Dask scheduler address, e.g. tcp://host:8786")

    @field_validator("address")
    @classmethod
    def _address_form(cls, value: str | None) -> str | None:
        if value is not None:
            check_scheduler_address(value, "executor.address")
        return value

    @model_validator(mode="after")
    def _dask_needs_address(self) -> ExecutorSpec:
        if self.kind == "dask" and not self.address:
            raise ValueError("executor.address: a dask executor needs the scheduler address, "
                             "e.g. tcp://127.0.0.1:8786 (or pass --scheduler)")
        return self


_ADDRESS = re.compile(r"^(?:(?:tcp|tls|ucx|ws|wss)://)?(?:\[[0-9A-Fa-f:]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$")


def check_scheduler_address(address: str, key: str = "--scheduler") -> str:
    """Check the form of a Dask scheduler address (``[tcp://]host:port``) before connecting.

    Raises
    ------
    ConfigError
        One line naming ``key``, the address and the expected form.
    """
    match = _ADDRESS.match(str(address).strip())
    if match is None or not 0 < int(match.group(1)) < 65536:
        raise ConfigError(f"{key}: got {show_value(address)}, expected a scheduler address of the form "
                          "tcp://host:port (e.g. tcp://127.0.0.1:8786)")
    return str(address).strip()


@dataclass(frozen=True)
class TaskFailure:
    """A task that raised: its key and the one-line error (``Type: message``)."""

    key: str
    message: str


class Executor:
    """Runs ``fn(item)`` for many items and yields ``(index, result)`` as tasks complete.

    A result is the return value or the exception raised by the task (the caller decides).
    """

    name = "executor"
    workers = 1

    def run(self, fn: Callable[[Any], Any], items: list[Any]) -> Iterator[tuple[int, Any]]:
        """Yield ``(index, fn(items[index]))`` as tasks finish, in any order; a task that raised
        yields its exception as the result."""
        raise NotImplementedError

    def close(self) -> None:
        """Release the workers (idempotent)."""

    def abort(self) -> None:
        """Release the workers now, dropping queued and running tasks (after an interruption)."""
        self.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def describe(self) -> str:
        """One line for provenance, e.g. ``local pool (2 workers)``."""
        return self.name


class SerialExecutor(Executor):
    """In-process execution, one task after the other (the reference for every other executor)."""

    name = "serial"

    def run(self, fn, items):
        for i, item in enumerate(items):
            try:
                result = fn(item)
            except Exception as exc:  # recorded as a per-task failure by run_tasks
                result = exc
            yield i, result

    def describe(self) -> str:
        return "serial (in-process)"


WATCHDOG_PERIOD_S = 0.5  # how often a pool worker checks that the run that started it is alive [s]


def _watch_parent(parent_pid: int) -> None:
    """Pool-worker initialiser: exit as soon as the process that started the pool is gone."""
    import threading
    import time

    def watch():
        while True:
            time.sleep(WATCHDOG_PERIOD_S)
            try:
                os.kill(parent_pid, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:  # pragma: no cover - pid reused by another user's process
                os._exit(1)

    threading.Thread(target=watch, name="saddlectl-parent-watchdog", daemon=True).start()


def _pool_context():
    methods = multiprocessing.get_all_start_methods()
    if "forkserver" in methods:
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["saddlectl.studies.map_tasks"])
        return ctx
    return multiprocessing.get_context("spawn")


class LocalPoolExecutor(Executor):
    """A pool of local worker processes (``concurrent.futures.ProcessPoolExecutor``).

    Parameters
    ----------
    workers : int, optional
        Number of processes (default: ``os.cpu_count()``).
    """

    name = "local"

    def __init__(self, workers: int | None = None):
        self.workers = int(workers or os.cpu_count() or 1)
        self._pool: futures.ProcessPoolExecutor | None = None

    def run(self, fn, items):
        if not items:
            return
        if self._pool is None:
            self._pool = futures.ProcessPoolExecutor(max_workers=min(self.workers, len(items)),
                                                     mp_context=_pool_context(),
                                                     initializer=_watch_parent,
                                                     initargs=(os.getpid(),))
        pending = {self._pool.submit(fn, item): i for i, item in enumerate(items)}
        try:
            for future in futures.as_completed(pending):
                try:
                    result = future.result()
                except Exception as exc:
                    result = exc
                yield pending[future], result
        finally:
            for future in pending:
                future.cancel()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def abort(self) -> None:
        if self._pool is not None:
            # queued tasks are cancelled; running workers exit with this process (watchdog)
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    def describe(self) -> str:
        return f"local process pool ({self.workers} workers)"


class DaskExecutor(Executor):
    """The workers of a Dask distributed scheduler.

    Parameters
    ----------
    address : str
        Scheduler address, e.g. ``tcp://127.0.0.1:8786``. The workers must be able to import
        saddlectl (same environment).
    timeout_s : float, optional
        Connection timeout [s] (default :data:`DASK_TIMEOUT_S`).

    Raises
    ------
    ConfigError
        If the scheduler cannot be reached.
    """

    name = "dask"

    def __init__(self, address: str, timeout_s: float | None = None):
        try:
            from distributed import Client
        except ImportError as exc:  # pragma: no cover - distributed is a dependency
            raise ConfigError(f"executor dask needs the 'distributed' package ({exc})") from None
        self.address = check_scheduler_address(address)
        try:
            self._client = Client(self.address, set_as_default=False,
                                  timeout=DASK_TIMEOUT_S if timeout_s is None else timeout_s)
        except (OSError, TimeoutError, ValueError) as exc:
            message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ConfigError(f"--scheduler {self.address}: cannot connect to the Dask scheduler "
                              f"({message}); start one with `dask scheduler` or omit --scheduler "
                              "to run locally") from None
        self.workers = max(1, sum(self._client.nthreads().values()))

    def run(self, fn, items):
        from distributed import as_completed

        if not items:
            return
        futs = [self._client.submit(fn, item, pure=False) for item in items]
        index = {f.key: i for i, f in enumerate(futs)}
        try:
            for future in as_completed(futs, loop=self._client.loop):
                try:
                    result = future.result()
                except Exception as exc:
                    result = exc
                yield index[future.key], result
        finally:
            self._client.cancel([f for f in futs if not f.done()])

    def close(self) -> None:
        client = getattr(self, "_client", None)
        if client is not None:
            client.close()
            self._client = None

    def describe(self) -> str:
        return f"dask scheduler {self.address} ({self.workers} worker threads)"


def make_executor(spec: ExecutorSpec | None = None, *, scheduler: str | None = None,
                  workers: int | None = None, default: str = "local") -> Executor:
    """Build the executor of a run.

    Parameters
    ----------
    spec : ExecutorSpec, optional
        The study's ``executor:`` section.
    scheduler : str, optional
        ``--scheduler ADDRESS``: a Dask scheduler (overrides ``spec``).
    workers : int, optional
        ``--workers N`` for the local pool (overrides ``spec.workers``; 1 runs in-process).
    default : {"local", "serial"}
        Kind used when neither ``spec`` nor ``scheduler`` is given.
    """
    if workers is not None and (isinstance(workers, bool) or int(workers) < 1):
        raise ConfigError(f"--workers: got {show_value(workers)}, expected an integer >= 1")
    if scheduler:
        return DaskExecutor(scheduler)
    kind = spec.kind if spec is not None else default
    n = workers if workers is not None else (spec.workers if spec is not None else None)
    if kind == "dask":
        return DaskExecutor(spec.address)
    if kind == "serial" or n == 1:
        return SerialExecutor()
    return LocalPoolExecutor(n)


# ------------------------------------------------------------------------------------ checkpoint
def fingerprint(*parts: Any) -> str:
    """Stable hash (16 hex digits) of JSON-able parts (study parameters, setup text, seed...)."""
    text = json.dumps([FINGERPRINT_VERSION, *parts], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _checksum(payload: str) -> str:
    return hashlib.sha256(payload.encode("utf-8")).hexdigest()[:16]


#: a record line: the checksum of the record's exact JSON text, then the record
_RECORD = re.compile(r'\{"checksum": "([0-9a-f]{16})", "record": (.*)\}')


class Checkpoint:
    """Finished task results of one study run, appended to a JSON-lines file as they complete.

    The first line is a header (the run's fingerprint and the file version); each further line is
    one task, ``{"checksum": ..., "record": {"key": ..., "value": ...}}``, the checksum being the
    first 16 hex digits of the SHA-256 of the record's JSON text. On ``resume`` a record that
    cannot be read, is cut short, or whose checksum does not match (a value edited by hand: a
    number, a string for a number, a column of another length, ``null``) is recomputed, and one
    :class:`~saddlectl.errors.ConfigWarning` says how many; so are the records of a version-1
    file (written before records had checksums), which cannot be checked.

    Parameters
    ----------
    path : Path or None
        File (``<results folder>/checkpoint.jsonl``); ``None`` keeps results in memory only.
    fingerprint : str
        Hash of everything the results depend on (see :func:`fingerprint`).
    resume : bool
        Load the results already in the file (if its fingerprint matches). Without ``resume`` an
        existing file is kept until this run records its first task, which replaces it
        (atomically); a study without batched tasks leaves it as it was (see
        :meth:`discard_previous`).

    Raises
    ------
    ConfigError
        ``resume`` with a checkpoint written for a different study (fingerprint mismatch) or
        without a header.
    OutputError
        The folder cannot be created or the resumed records cannot be written back.
    """

    def __init__(self, path: str | Path | None, fingerprint: str, resume: bool = False):
        self.path = Path(path) if path is not None else None
        self.fingerprint = fingerprint
        self.done: dict[str, Any] = {}
        self.loaded = 0
        #: records of this run on disk (None: the file is not this run's yet)
        self._on_disk: int | None = None
        if self.path is None:
            return
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"{self.path.parent}: cannot create the folder of the checkpoint "
                              f"({os_reason(exc)})", path=self.path, reason=os_reason(exc)) from None
        if resume and self.path.is_file():
            self._load()
        self.loaded = len(self.done)
        if self.done:  # rewrite the resumed records (atomically): no damaged line stays behind
            lines = [self._header_line()] + [_record_line(k, v) for k, v in self.done.items()]
            self._write("".join(line + "\n" for line in lines), records=len(self.done))

    def _header_line(self) -> str:
        return json.dumps({"fingerprint": self.fingerprint, "version": CHECKPOINT_VERSION})

    def _load(self) -> None:
        try:
            text = self.path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"--resume: cannot read {self.path} ({exc}); run with --overwrite "
                              "to start again") from None
        lines = text.splitlines()
        if not lines:
            return  # an empty file: nothing finished yet
        try:
            header = json.loads(lines[0])
        except json.JSONDecodeError:
            header = None
        if not isinstance(header, dict) or "fingerprint" not in header:
            raise ConfigError(f"--resume: {self.path} has no checkpoint header on its first line "
                              "(the file is damaged or not a saddlectl checkpoint); run with "
                              "--overwrite to start again")
        if header["fingerprint"] != self.fingerprint:
            raise ConfigError(
                f"--resume: {self.path} was written for different study parameters or setup "
                f"(fingerprint {header['fingerprint']!r}, this run {self.fingerprint!r}); "
                "run with --overwrite to start again")
        records = [line for line in lines[1:] if line.strip()]
        if header.get("version", 1) != CHECKPOINT_VERSION:
            if records:
                warnings.warn(f"--resume: {self.path} is a version-{header.get('version', 1)} "
                              "checkpoint, whose records have no checksum: its "
                              f"{len(records)} tasks are recomputed", ConfigWarning, stacklevel=3)
            return
        cut_short = not text.endswith("\n")  # the last line, if an interruption cut it
        bad = 0
        for i, line in enumerate(records):
            entry = _read_record(line)
            if entry is None:
                bad += not (cut_short and i == len(records) - 1)
            else:
                self.done[entry[0]] = entry[1]
        if bad:
            warnings.warn(f"--resume: {self.path}: {bad} of {len(records)} task records are "
                          "damaged or were edited (unreadable, or the checksum does not match) "
                          "and are recomputed", ConfigWarning, stacklevel=3)

    def record(self, key: str, value: Any) -> None:
        """Store one finished task (written to disk, flushed and synced, before returning).

        Raises
        ------
        OutputError
            One line naming the file, the operating system's reason and what stays on disk (the
            results folder was removed, the disk is full...).
        """
        self.done[key] = value
        if self.path is None:
            return
        line = _record_line(key, value) + "\n"
        if self._on_disk is None:  # this run's first record replaces an earlier file, header first
            self._write(self._header_line() + "\n" + line, records=1)
            return
        try:
            append_synced(self.path, line)
        except OSError as exc:
            raise self._error(exc) from None
        self._on_disk += 1

    @property
    def recorded(self) -> int:
        """How many tasks of this run (resumed ones included) are in the file."""
        return self._on_disk or 0

    def discard_previous(self) -> None:
        """Remove the file if this run has not written it: the checkpoint of an earlier run,
        whose results have just been replaced."""
        if self.path is not None and self._on_disk is None:
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()

    def _write(self, text: str, *, records: int) -> None:
        try:
            write_atomic(self.path, text)
        except OSError as exc:
            raise self._error(exc) from None
        self._on_disk = records

    def _error(self, exc: OSError) -> OutputError:
        folder, reason = self.path.parent, os_reason(exc)
        if not folder.is_dir():
            return OutputError(f"--out: {folder} was removed during the run (cannot record a "
                               f"finished task in {self.path.name}); nothing is kept: rerun the "
                               "study", path=self.path, reason=reason)
        kept = (f"the {self._on_disk} tasks recorded before stay in it: free space and rerun "
                "with --resume" if self._on_disk else "no task of this run was recorded: free "
                "space and rerun")
        return OutputError(f"--out: cannot record a finished task in {self.path} ({reason}); "
                           f"{kept}", path=self.path, reason=reason)


def _record_line(key: str, value: Any) -> str:
    payload = dumps_lossless({"key": key, "value": value})
    return f'{{"checksum": "{_checksum(payload)}", "record": {payload}}}'


def _read_record(line: str) -> tuple[str, Any] | None:
    """``(key, value)`` of a record line, or None if it is damaged or was edited."""
    match = _RECORD.fullmatch(line.strip())
    if match is None or _checksum(match.group(2)) != match.group(1):
        return None
    try:
        entry = loads_lossless(match.group(2))
    except (json.JSONDecodeError, KeyError, TypeError, ValueError):
        return None
    if not isinstance(entry, dict) or not isinstance(entry.get("key"), str) or "value" not in entry:
        return None
    return entry["key"], entry["value"]


@dataclass(frozen=True)
class _Raised:
    """What a task of a chunk raised, as a picklable one-liner (exception objects may not be)."""

    type_name: str
    message: str


@dataclass(frozen=True)
class _Chunk:
    """Consecutive tasks sent to one worker (an object, not a tuple: Dask reads a tuple that starts
    with a callable as a task of its graph)."""

    fn: Callable[[Any], Any]
    items: tuple[Any, ...]


def _run_chunk(chunk: _Chunk) -> list[Any]:
    """Worker side of a chunk: ``fn(item)`` for each item, a :class:`_Raised` for one that raised."""
    out = []
    for item in chunk.items:
        try:
            out.append(chunk.fn(item))
        except ConfigError:  # bad input: travels back as itself and stops the run (run_tasks)
            raise
        except Exception as exc:  # recorded per task by run_tasks
            out.append(_Raised(type(exc).__name__, str(exc).splitlines()[0] if str(exc) else ""))
    return out


def check_payloads(tasks: Mapping[str, Any]) -> None:
    """Refuse task payloads that are not typed: each must be a frozen dataclass instance.

    A frozen dataclass per kind of task says what a task needs (its fields), pickles by reference
    to an importable class and cannot be changed after the key was chosen.

    Parameters
    ----------
    tasks : mapping of str to payload

    Raises
    ------
    TypeError
        Naming the first task key whose payload is not a frozen dataclass instance.
    """
    for key, item in tasks.items():
        params = getattr(type(item), "__dataclass_params__", None)
        if params is None or not params.frozen:
            raise TypeError(f"task {key!r}: the payload is a {type(item).__name__}, expected an "
                            "instance of a frozen dataclass (@dataclass(frozen=True))")


def run_tasks(fn: Callable[[Any], Any], tasks: Mapping[str, Any], *, executor: Executor | None = None,
              checkpoint: Checkpoint | None = None,
              progress: Callable[[Iterable, str, int], Iterable] | None = None,
              desc: str = "tasks", chunk_size: int = 1) -> dict[str, Any]:
    """Run ``fn(item)`` for every ``key: item`` of ``tasks`` that the checkpoint does not hold yet.

    Parameters
    ----------
    fn : callable
        Importable top-level function (pickled by reference for worker processes).
    tasks : mapping of str to item
        Task keys (unique, stable across runs: they index the checkpoint) and their inputs.
    executor : Executor, optional
        Default :class:`SerialExecutor`.
    checkpoint : Checkpoint, optional
        Finished results to skip, and where new ones are recorded as they complete.
    progress : callable, optional
        ``progress(iterable, desc, total)`` wrapping the stream of completions (a progress bar).
    desc : str
        Progress label.
    chunk_size : int
        Tasks sent to a worker at once (consecutive pending tasks, in the order of ``tasks``): a
        chunk of short tasks costs one round trip. The results do not depend on it (each task is
        ``fn(item)`` alone), nor on the executor.

    Returns
    -------
    dict
        ``key -> result`` for every task, in the order of ``tasks``; a task that raised gives a
        :class:`TaskFailure`.

    Raises
    ------
    ConfigError
        Raised by a task (bad input is not a per-task failure), unchanged, from any executor (the
        tasks recorded before it stay in the checkpoint).
    """
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
        raise ConfigError(f"chunk_size: got {show_value(chunk_size)}, expected an integer >= 1")
    executor = executor or SerialExecutor()
    done = dict(checkpoint.done) if checkpoint is not None else {}
    keys = [k for k in tasks if k not in done]
    results: dict[str, Any] = {k: done[k] for k in tasks if k in done}
    chunks = [keys[i:i + chunk_size] for i in range(0, len(keys), chunk_size)]
    logger.info("%s: %d tasks%s on %s%s", desc, len(keys),
                f" in {len(chunks)} chunks" if chunk_size > 1 else "", executor.describe(),
                f" ({len(tasks) - len(keys)} done before)" if len(keys) < len(tasks) else "")
    completions = executor.run(_run_chunk, [_Chunk(fn, tuple(tasks[k] for k in chunk))
                                            for chunk in chunks])
    stream = completions if progress is None else progress(completions, desc, len(chunks))
    for i, values in stream:
        if isinstance(values, ConfigError):  # bad input is no per-task failure: raised unchanged
            if isinstance(completions, Generator):
                completions.close()  # the executor cancels the tasks not yet started
            raise values
        if isinstance(values, BaseException):  # the chunk itself failed (a worker died)
            values = [values] * len(chunks[i])
        for key, value in zip(chunks[i], values, strict=True):
            if isinstance(value, BaseException | _Raised):
                kind = value.type_name if isinstance(value, _Raised) else type(value).__name__
                message = value.message if isinstance(value, _Raised) else (
                    str(value).splitlines()[0] if str(value) else "")
                results[key] = TaskFailure(key, f"{kind}: {message}"[:500])
                logger.info("%s: task %s failed (%s)", desc, key, results[key].message)
                continue
            results[key] = value
            if checkpoint is not None:
                checkpoint.record(key, value)
    return {k: results[k] for k in tasks}
