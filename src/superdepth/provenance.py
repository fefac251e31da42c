"""Which code made a result, and when: every run's ``metrics.json`` and every table row carries them, so a figure
can be traced to its commit and date even after its run folder is gone (a run is reused on the hash of its
overrides alone, across code changes)."""

from __future__ import annotations

import datetime
import subprocess
from pathlib import Path
from typing import Any

from superdepth import __version__

__all__ = ["code_identity", "utc_timestamp"]

_PACKAGE_DIR = Path(__file__).resolve().parent


def utc_timestamp() -> str:
    """Now, as an ISO 8601 UTC timestamp to the second (``2026-12-22T15:49:04Z``)."""
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def _git(*args: str) -> str | None:
    try:
        completed = subprocess.run(
            ["git", "-C", str(_PACKAGE_DIR), *args], capture_output=True, text=True, timeout=10, check=False
        )
    except (OSError, subprocess.SubprocessError):  # no git, or a hung file system
        return None
    return completed.stdout.strip() if completed.returncode == 0 else None


def code_identity() -> dict[str, Any]:
    """``{"version", "commit"}``: the package version and, for a git checkout of this project, ``git describe
    --always --dirty`` of it (``-dirty``: uncommitted changes were part of the run); ``commit`` is ``None`` for an
    installed wheel, or where the package sits inside some other repository (a venv in a user's project)."""
    commit = None
    top = _git("rev-parse", "--show-toplevel")
    if top is not None and (Path(top).resolve() / "src" / "superdepth") == _PACKAGE_DIR:
        commit = _git("describe", "--always", "--dirty", "--abbrev=12")
    return {"version": __version__, "commit": commit}
