"""Shared helpers of the test suite (plain functions and paths; the fixtures are in ``conftest.py``).

Importable as ``testkit`` because ``pyproject.toml`` puts ``tests/`` on ``sys.path`` (``pythonpath``).
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
STUDIES = ROOT / "studies"

#: the message of a full disk (ENOSPC), as the tests of kept results expect it
FULL = "No space left on device"


def alter(folder, **changes):
    """Rewrite results.nc with ``design_<name>`` replaced by f(values) (or dropped for None)."""
    from saddlectl.io.datasets import read_dataset, write_dataset

    ds = read_dataset(folder / "results.nc")
    for name, change in changes.items():
        if change is None:
            ds = ds.drop_vars("design_" + name)
        else:
            attrs = ds["design_" + name].attrs
            ds["design_" + name] = (ds["design_" + name].dims, change(ds["design_" + name].values.copy()))
            ds["design_" + name].attrs.update(attrs)
    write_dataset(ds, folder / "results.nc")


def full_disk(monkeypatch, endswith: str, *, after: int = 0) -> None:
    """``os.write`` to a file whose path ends with ``endswith`` fails with ENOSPC after ``after``
    successful writes to such files (a disk that fills up)."""
    if not Path("/proc/self/fd").is_dir():
        pytest.skip("needs /proc/self/fd to tell the files apart")
    real, done = os.write, []

    def write(fd, data):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            target = ""
        if target.endswith(endswith):
            if len(done) >= after:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            done.append(fd)
        return real(fd, data)

    monkeypatch.setattr(os, "write", write)


def leftovers(folder):
    """Temporary files and staging folders left anywhere under ``folder``."""
    from saddlectl.studies import runner

    return [p for p in Path(folder).rglob("*") if p.name.endswith(".tmp") or p.name == runner.STAGING_DIR]
