"""Provenance attributes stored with every results dataset."""

from __future__ import annotations

import datetime as _dt
import subprocess
from importlib import metadata
from pathlib import Path


def package_version() -> str:
    """Installed version of saddlectl (or ``"unknown"`` when run from a source tree)."""
    try:
        return metadata.version("saddlectl")
    except metadata.PackageNotFoundError:
        return "unknown"


def git_revision() -> str:
    """Git revision of the source tree of the package, or ``""`` if there is none."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True,
                             timeout=5, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""


def provenance(study_text: str, setup_text: str, seed: int, smoke: bool, kind: str) -> dict:
    """Attributes recording how a dataset was made."""
    return {
        "study_yaml": study_text,
        "setup_yaml": setup_text,
        "saddlectl_version": package_version(),
        "git_revision": git_revision(),
        "seed": int(seed),
        "smoke": int(smoke),
        "kind": kind,
        "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
