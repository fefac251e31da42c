"""Checkpoint files that survive any kill, and a resume that finds the newest one that is whole.

Lightning's own atomic save writes into a temporary file in ``$TMPDIR`` and moves it into place; when
``$TMPDIR`` is on another filesystem than the run folder (a node-local temp folder, run folders on NFS or
Lustre) the move is a copy over the existing file, and a kill during it leaves a truncated ``last.ckpt``
and a partial temp file. ``AtomicCheckpointIO`` writes the temporary file next to the checkpoint, on the same
filesystem, fsyncs it and renames it into place with ``os.replace`` (atomic on POSIX): at every moment the
checkpoint's name holds either the old or the new file, whole. A ``last.ckpt`` being replaced is first
renamed to ``last-previous.ckpt``, so the step before survives too (the newest file can still be damaged
after the fact: a full disk, a faulty copy). A failed or interrupted write removes its temporary file; a
hard kill cannot, so ``remove_stale_partials`` clears them when the next run on the folder starts.
``resume_candidates`` / ``choose_resume_checkpoint`` give ``ckpt_path=last`` the newest readable file.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from lightning.fabric.plugins.io.torch_io import TorchCheckpointIO

from superdepth.run_folder import LAST_NAME, PREVIOUS_NAME

__all__ = [
    "AtomicCheckpointIO",
    "LAST_NAME",
    "PARTIAL_SUFFIX",
    "PREVIOUS_NAME",
    "choose_resume_checkpoint",
    "remove_stale_partials",
    "write_atomic",
]

log = logging.getLogger(__name__)

PARTIAL_SUFFIX = ".partial"


def _fsync_directory(directory: Path) -> None:
    try:
        descriptor = os.open(directory, os.O_RDONLY)
    except OSError:  # e.g. Windows: directories cannot be opened; the rename is durable enough there
        return
    try:
        os.fsync(descriptor)
    except OSError:
        pass
    finally:
        os.close(descriptor)


def write_atomic(path: str | Path, write: Callable[[Any], None], keep_previous: Path | None = None) -> None:
    """Write ``path`` through ``write(file)`` into ``.<name>.<pid>.partial`` beside it, fsync, and rename.

    ``keep_previous``: where an existing ``path`` is moved just before the new file takes its name (None:
    it is replaced). On any exception (also KeyboardInterrupt) the partial file is removed and ``path`` is
    untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.{os.getpid()}{PARTIAL_SUFFIX}")
    try:
        with open(partial, "wb") as file:
            write(file)
            file.flush()
            os.fsync(file.fileno())
        if keep_previous is not None and path.exists():
            os.replace(path, keep_previous)
        os.replace(partial, path)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    _fsync_directory(path.parent)


class AtomicCheckpointIO(TorchCheckpointIO):
    """``TorchCheckpointIO`` whose saves are atomic on the checkpoint's own filesystem (see the module doc)."""

    def save_checkpoint(self, checkpoint: dict[str, Any], path: Any, storage_options: Any | None = None) -> None:
        if storage_options is not None:
            raise TypeError(f"{type(self).__name__}.save_checkpoint takes no storage_options, got {storage_options!r}")
        path = Path(path)
        previous = path.with_name(PREVIOUS_NAME) if path.name == LAST_NAME else None
        write_atomic(path, lambda file: torch.save(checkpoint, file), keep_previous=previous)


def remove_stale_partials(ckpt_dir: str | Path) -> list[Path]:
    """Remove the temporary files that killed writers left in ``ckpt_dir``; returns them.

    Call it only while holding the run folder (``superdepth.run_folder``): no other writer is then alive.
    """
    ckpt_dir = Path(ckpt_dir)
    if not ckpt_dir.is_dir():
        return []
    stale = sorted(p for p in ckpt_dir.glob(f".*{PARTIAL_SUFFIX}") if p.is_file())
    for path in stale:
        path.unlink(missing_ok=True)
    if stale:
        log.info("removed %d partial checkpoint file(s) left by an interrupted write in %s", len(stale), ckpt_dir)
    return stale


def choose_resume_checkpoint(
    ckpt_dir: str | Path, is_readable: Callable[[Path], str | None]
) -> tuple[Path, str | None]:
    """The checkpoint ``ckpt_path=last`` resumes from: ``last.ckpt``, or ``last-previous.ckpt`` when the
    former is missing or unreadable.

    ``is_readable(path)`` returns None for a whole checkpoint, else why it is not. Returns ``(path, note)``,
    ``note`` naming both files when the fallback was taken; raises ``FileNotFoundError`` when there is
    neither file and ``ValueError`` naming both when neither is readable.
    """
    ckpt_dir = Path(ckpt_dir)
    last, previous = ckpt_dir / LAST_NAME, ckpt_dir / PREVIOUS_NAME
    if not last.is_file() and not previous.is_file():
        raise FileNotFoundError(f"no {last}")
    problems: dict[Path, str] = {}
    for candidate in (last, previous):
        if not candidate.is_file():
            problems[candidate] = "missing"
            continue
        problem = is_readable(candidate)
        if problem is None:
            note = None
            if candidate == previous:
                note = (
                    f"{last} is {problems[last]}: resuming from {previous}, the checkpoint written before it "
                    "(the steps since are trained again)"
                )
            return candidate, note
        problems[candidate] = problem
    raise ValueError("; ".join(f"{path}: {why}" for path, why in problems.items()))
