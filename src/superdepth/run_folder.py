"""A training run owns its run folder: one writer at a time, and a finished or resumable run is never replaced
by accident.

- ``hold_run_folder`` takes an exclusive advisory lock (``fcntl.flock``) on ``<run dir>/.superdepth.lock``
  for as long as the run writes, with the holder's pid and host written into the file; a second training in
  the same folder is refused with ``RunFolderError`` naming that pid. The kernel drops the lock when the
  process dies, however it dies, so a killed run never leaves the folder locked. (flock works on local
  filesystems and on NFS v4 / Lustre mounted with ``flock``; where the filesystem has no locks the
  guard says so in a warning and goes on.)
- ``check_fresh_run_folder`` refuses a new (not resumed) run into a folder that already holds a run's
  results (``metrics.json``, ``checkpoints/*.ckpt``) unless ``overwrite=true``, which removes them first.
- ``requeued_resume``: a job that SLURM requeued (after pre-emption or a time limit) is started again with the
  same command line, which has no ``ckpt_path=last``; it resumes its folder's last checkpoint instead of being
  refused (or, with ``overwrite=true``, of wiping its own progress).

Only the process of global rank 0 holds the folder: under DDP the other ranks are started by it (or by
SLURM beside it) and write into the same folder under its lock.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import socket
from collections.abc import Iterator
from pathlib import Path

from superdepth.errors import RunFolderError

__all__ = [
    "LAST_NAME",
    "LOCK_NAME",
    "PREVIOUS_NAME",
    "RUN_RESULTS",
    "check_fresh_run_folder",
    "hold_run_folder",
    "is_global_rank_zero",
    "requeued_resume",
    "slurm_restart_count",
]

log = logging.getLogger(__name__)

LOCK_NAME = ".superdepth.lock"
# The resumable checkpoints in <run dir>/checkpoints (superdepth.checkpoint_io writes them), named here so that
# what only looks at a run folder (this module, the table drivers) needs no torch.
LAST_NAME = "last.ckpt"
PREVIOUS_NAME = "last-previous.ckpt"
# What a run writes that a new run would replace or mix with (TensorBoard events of two runs interleave).
# What a run writes (conf/logger/: tensorboard/, csv/, mlruns/ of the file-store MLflow, wandb/).
RUN_RESULTS = ("metrics.json", "checkpoints", "tensorboard", "csv", "mlruns", "wandb")


def is_global_rank_zero() -> bool:
    """Whether this process is global rank 0 (or no distributed launcher is involved), from the environment
    variables that torchrun, Lightning's DDP launcher and SLURM set."""
    for name in ("RANK", "SLURM_PROCID"):
        value = os.environ.get(name)
        if value not in (None, ""):
            return value.strip() == "0"
    local, node = os.environ.get("LOCAL_RANK", "0"), os.environ.get("NODE_RANK", os.environ.get("GROUP_RANK", "0"))
    return local.strip() in ("", "0") and node.strip() in ("", "0")


def _holder(lock_path: Path) -> str:
    try:
        text = lock_path.read_text().strip()
    except OSError:
        text = ""
    return text or "another process"


@contextlib.contextmanager
def hold_run_folder(run_dir: str | Path) -> Iterator[Path]:
    """Hold the run folder's lock for the body; ``RunFolderError`` if another process holds it."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    lock_path = run_dir / LOCK_NAME
    try:
        import fcntl  # POSIX only (the except below)
    except ImportError:  # Windows: no advisory locks; concurrent runs in one folder are the user's concern there
        yield run_dir
        return
    with open(lock_path, "a+") as handle:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RunFolderError(
                f"run folder {run_dir} is in use by {_holder(lock_path)} (lock {lock_path}): wait for that run to "
                "end, or give this one another hydra.run.dir"
            ) from None
        except OSError as error:  # a filesystem without locks: say so, do not stop a run for it
            log.warning("cannot lock the run folder %s (%s): concurrent runs in it are not detected", run_dir, error)
            yield run_dir
            return
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()} on {socket.gethostname()}\n")
        handle.flush()
        try:
            yield run_dir
        finally:
            handle.seek(0)
            handle.truncate()
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


def slurm_restart_count() -> int:
    """How many times SLURM has restarted this job (``SLURM_RESTART_COUNT``, set in a requeued job), else 0."""
    value = os.environ.get("SLURM_RESTART_COUNT", "").strip()
    return int(value) if value.isdigit() else 0


def requeued_resume(run_dir: str | Path, ckpt_path: object) -> str | None:
    """``"last"`` where a requeued SLURM job with no ``ckpt_path`` finds a checkpoint in its run folder, else None.

    A requeued job runs the same command line again (hydra-submitit-launcher's requeue, or ``scontrol requeue``
    of an sbatch script), so it names no checkpoint: without this it would be refused as a new run into a folder
    that holds one. Every rank of a DDP job sees the same environment and folder, so all of them decide alike.
    """
    restarts = slurm_restart_count()
    if ckpt_path not in (None, "", "null") or restarts == 0:
        return None
    ckpt_dir = Path(run_dir) / "checkpoints"
    if not any((ckpt_dir / name).is_file() for name in (LAST_NAME, PREVIOUS_NAME)):
        return None
    log.warning(
        "requeued SLURM job (SLURM_RESTART_COUNT=%d): resuming %s from its last checkpoint (ckpt_path=last)",
        restarts,
        run_dir,
    )
    return "last"


def check_fresh_run_folder(run_dir: str | Path, overwrite: bool) -> list[Path]:
    """Before a new (not resumed) run: refuse a folder holding a run's results, or with ``overwrite`` remove
    them; returns what was removed."""
    run_dir = Path(run_dir)
    ckpt_dir = run_dir / "checkpoints"
    held = [run_dir / "metrics.json"] if (run_dir / "metrics.json").is_file() else []
    held += sorted(ckpt_dir.glob("*.ckpt")) if ckpt_dir.is_dir() else []
    if not held:
        return []
    if not overwrite:
        names = ", ".join(str(p.relative_to(run_dir)) for p in held[:4]) + (" ..." if len(held) > 4 else "")
        raise RunFolderError(
            f"hydra.run.dir={run_dir} already holds a run ({names}): resume it with ckpt_path=last, replace it "
            "with overwrite=true, or give this run another hydra.run.dir"
        )
    removed = []
    for name in RUN_RESULTS:
        path = run_dir / name
        if path.is_dir():
            shutil.rmtree(path)
            removed.append(path)
        elif path.exists():
            path.unlink()
            removed.append(path)
    log.warning("overwrite=true: removed the previous run's %s from %s", ", ".join(p.name for p in removed), run_dir)
    return removed
