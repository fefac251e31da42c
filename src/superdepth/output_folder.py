"""The output folder of an entry point that writes files (predict, evaluate, export): checked before anything is
created, then created, with the command's log copied into it.

Hydra would create ``hydra.run.dir`` before the command's own code runs, so these commands run Hydra in the
current folder (``hydra.run.dir: .``, logging to the console only) and create ``output_dir`` themselves once the
configuration is known to be good: a bad key or input leaves nothing behind, and an ``output_dir`` that is a file
is one clear error instead of a traceback.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from superdepth.errors import ConfigError

__all__ = ["LOG_FORMAT", "check_output_dir", "create_output_dir", "log_file"]

# The format of Hydra's default job log, kept for the logs these commands write themselves.
LOG_FORMAT = "[%(asctime)s][%(name)s][%(levelname)s] - %(message)s"


def check_output_dir(value: Any, key: str = "output_dir") -> Path:
    """``value`` as a path, if it is a folder or can be created as one; creates nothing.

    Raises:
        ConfigError: naming ``key``, when the path is a file, lies under a file, or under a folder that cannot
            be written.
    """
    path = Path(str(value)).expanduser()
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{key}={value}: exists and is not a folder")
    ancestor = path
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ConfigError(f"{key}={value}: cannot be created, {ancestor} is not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ConfigError(f"{key}={value}: cannot be created or written, {ancestor} is not writable")
    return path


def create_output_dir(value: Any, key: str = "output_dir") -> Path:
    """:func:`check_output_dir`, then create the folder (and its parents)."""
    path = check_output_dir(value, key)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ConfigError(f"{key}={value}: cannot create it ({error})") from error
    return path


class _FolderWaitingFileHandler(logging.Handler):
    """Appends formatted records to ``path`` once its folder exists; holds them in memory until then."""

    def __init__(self, path: Path) -> None:
        super().__init__()
        self.path = Path(path)
        self._held: list[str] = []
        self._stream = None

    def _open_if_possible(self) -> bool:
        if self._stream is None and self.path.parent.is_dir():
            self._stream = open(self.path, "a", encoding="utf-8")  # kept open between records; closed in close()
            self._stream.writelines(line + "\n" for line in self._held)
            self._held.clear()
        return self._stream is not None

    def emit(self, record: logging.LogRecord) -> None:
        try:
            line = self.format(record)
            if self._open_if_possible():
                self._stream.write(line + "\n")
                self._stream.flush()
            else:
                self._held.append(line)
        except Exception:  # logging must never raise into the caller (the logging module's own rule)
            self.handleError(record)

    def close(self) -> None:
        try:
            self._open_if_possible()  # the folder may have been created after the last record
            if self._stream is not None:
                self._stream.close()
                self._stream = None
        finally:
            super().close()


@contextlib.contextmanager
def log_file(path: Path, wait_for_folder: bool = False) -> Iterator[None]:
    """Copy the log records into ``path`` (appending) while the block runs, in Hydra's job-log format.

    With ``wait_for_folder``, the folder of ``path`` need not exist yet: records are held in memory until it
    does (the command creates it once its configuration is checked) and are dropped if it never does, so a
    command that fails its checks leaves no folder and no log behind.
    """
    handler = _FolderWaitingFileHandler(path) if wait_for_folder else logging.FileHandler(path)
    handler.setFormatter(logging.Formatter(LOG_FORMAT))
    root = logging.getLogger()
    root.addHandler(handler)
    try:
        yield
    finally:
        root.removeHandler(handler)
        handler.close()
