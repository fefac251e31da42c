"""Callbacks of the training entry point."""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path
from typing import Any

import lightning.pytorch as pl
from lightning.pytorch.callbacks import Checkpoint, RichProgressBar
from lightning.pytorch.utilities.exceptions import SIGTERMException

__all__ = ["LastCheckpoint", "RunClock", "StepProgressBar"]

log = logging.getLogger(__name__)


class LastCheckpoint(Checkpoint):
    """Keep ``<dirpath>/last.ckpt`` at the state a run reached, whatever ended it, so ``ckpt_path=last`` resumes.

    - ``max_steps`` reached mid-epoch: saved in ``on_train_batch_end`` of the last step, while the loops still
      describe the running epoch (after ``fit`` returns they count that epoch as done, and a resume would
      start the next epoch's data order at the wrong position).
    - ``max_epochs`` reached: saved in ``on_train_end``, at the end of the last epoch.
    - an exception or Ctrl-C: saved in ``on_exception``; the interrupted batch is redone on resume.

    - after every validation during fitting, and every ``every_n_train_steps`` optimiser steps where set, so a
      hard kill loses at most what came since.

    It is the only writer of ``last.ckpt`` (one write per step at most); the writes go through the trainer's
    checkpoint IO (``superdepth.checkpoint_io.AtomicCheckpointIO`` in ``superdepth.train``).

    Unlike Lightning's ``OnExceptionCheckpoint``, it does not make a later ``fit()`` resume implicitly.

    A ``Checkpoint`` subclass, so that Lightning runs it after the ``ModelCheckpoint`` (it moves checkpoint callbacks
    to the end of the list, in their order): the state each ``last.ckpt`` records then names the best checkpoint of
    the validation just done, not the one ``ModelCheckpoint`` is about to delete, and a resumed run tests its best
    weights. ``ModelCheckpoint`` must save in ``on_validation_end`` for that (``save_on_train_epoch_end: false``,
    conf/callbacks/default.yaml): by default it saves in ``on_train_epoch_end``, after this callback's validation
    save, when validation runs once per epoch.
    """

    def __init__(self, dirpath: str | Path, every_n_train_steps: int | None = None) -> None:
        if every_n_train_steps is not None and (isinstance(every_n_train_steps, bool) or int(every_n_train_steps) < 1):
            raise ValueError(f"every_n_train_steps must be None or >= 1, got {every_n_train_steps!r}")
        self.path = Path(dirpath) / "last.ckpt"
        self.every_n_train_steps = int(every_n_train_steps) if every_n_train_steps is not None else None
        self._saved_at_step: int | None = None

    def _save(self, trainer: pl.Trainer) -> None:
        if trainer.global_step > 0 and self._saved_at_step != trainer.global_step:
            trainer.save_checkpoint(self.path, weights_only=False)
            self._saved_at_step = trainer.global_step

    def on_train_batch_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule, *args: Any) -> None:
        every = self.every_n_train_steps
        if 0 < trainer.max_steps <= trainer.global_step or (every and trainer.global_step % every == 0):
            self._save(trainer)

    def on_validation_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        if trainer.training or (trainer.state.fn == "fit" and not trainer.sanity_checking):
            self._save(trainer)

    def on_train_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        self._save(trainer)

    def on_exception(self, trainer: pl.Trainer, pl_module: pl.LightningModule, exception: BaseException) -> None:
        if trainer.world_size > 1 and not isinstance(exception, SIGTERMException):
            # Saving is collective (a barrier): an exception of one rank alone (out of memory on one GPU, a bad
            # file) would wait there for ever while the others wait in the gradient all-reduce. Lightning raises a
            # SIGTERM on every rank together; anything else leaves the last validation's or periodic last.ckpt.
            log.warning(
                "%s on one of %d processes: last.ckpt is not rewritten (it holds step %s); resume from it",
                type(exception).__name__,
                trainer.world_size,
                self._saved_at_step if self._saved_at_step is not None else "of the last save",
            )
            return
        self._save(trainer)


class RunClock(pl.Callback):
    """The wall time a run has trained for, carried through its checkpoints so that a resumed run counts the
    invocations before it.

    ``elapsed_s()``: seconds since ``started`` (a ``time.perf_counter()`` reading; the invocation's start) plus
    ``carried_s``, what the checkpoint it resumed from had recorded: the earlier invocations' time up to that
    checkpoint. Work a killed invocation did after its last checkpoint is redone on resume and counted once.
    A checkpoint written before this callback existed carries nothing (``carried_s`` 0). Only a ``fit`` resumes
    the clock: ``trainer.test(ckpt_path=...)`` restores its checkpoint's callback states too, and must not set
    the run's clock back to the time that checkpoint was written.
    """

    def __init__(self, started: float | None = None) -> None:
        self.started = time.perf_counter() if started is None else float(started)
        self.carried_s = 0.0
        self._stage: str | None = None

    def setup(self, trainer: pl.Trainer, pl_module: pl.LightningModule, stage: str) -> None:
        # Lightning calls setup before it restores a checkpoint's states
        self._stage = stage

    def elapsed_s(self) -> float:
        return self.carried_s + time.perf_counter() - self.started

    def state_dict(self) -> dict[str, Any]:
        return {"elapsed_s": self.elapsed_s()}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        value = state_dict.get("elapsed_s")
        # A checkpoint is data: a number that no clock could have written is refused, not summed.
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
            raise ValueError(f"checkpoint callbacks.RunClock.elapsed_s must be a finite number >= 0, got {value!r}")
        if self._stage in (None, "fit"):
            self.carried_s = float(value)


class StepProgressBar(RichProgressBar):
    """Lightning's rich progress bar, but a run bounded by steps (``trainer.max_epochs=-1`` with
    ``trainer.max_steps`` set, as every experiment here is) reads ``Epoch 3 · step 97/800``: Lightning prints
    ``Epoch 3/{max_epochs - 1}``, i.e. ``Epoch 3/-2``, and nothing of the step budget that ends the run.
    """

    def _bounded_by_steps(self) -> bool:
        max_epochs = self.trainer.max_epochs
        return (max_epochs is None or max_epochs < 0) and self.trainer.max_steps > 0

    def _get_train_description(self, current_epoch: int) -> str:
        if not self._bounded_by_steps():
            return super()._get_train_description(current_epoch)
        description = f"Epoch {current_epoch} · step {self.trainer.global_step}/{self.trainer.max_steps}"
        # Padded to the validation bar's description, as Lightning does, so the bars do not flicker.
        return f"{description:{len(self.validation_description)}}"

    def on_train_batch_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule, *args: Any, **kwargs: Any) -> None:
        # Lightning sets the description once per epoch; the step count moves with every batch.
        if self._bounded_by_steps() and self.progress is not None and self.train_progress_bar_id is not None:
            self.progress.update(
                self.train_progress_bar_id, description=self._get_train_description(trainer.current_epoch)
            )
        super().on_train_batch_end(trainer, pl_module, *args, **kwargs)
