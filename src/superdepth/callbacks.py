"""Callbacks of the training entry point."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import lightning.pytorch as pl

__all__ = ["LastCheckpoint"]


class LastCheckpoint(pl.Callback):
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
        self._save(trainer)
