"""A validation metric that every validation improves, for tests of what the best checkpoint is."""

from __future__ import annotations

import lightning.pytorch as pl


class StepAsValidationMetric(pl.Callback):
    """Logs ``val/step``, the global step, at every validation: with ``monitor=val/step mode=max`` each
    validation's checkpoint is a new best and replaces the previous one (``save_top_k=1``)."""

    def on_validation_epoch_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        pl_module.log("val/step", float(trainer.global_step))
