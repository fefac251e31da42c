# Callbacks of superdepth-train, one node each; a node set to null is off (callbacks.lr_monitor=null).
# LastCheckpoint (checkpoints/last.ckpt whatever ends the run) is always on and not configured here: resuming
# and the durability guarantees depend on it (docs/trust_and_durability.md).
# Required: the best checkpoint(s), in <run dir>/checkpoints/; the test step scores the best one.
model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  # auto: val/abs_rel where validation has depth ground truth; the self-supervised val/loss in the pose stage
  # and on data without depth ground truth (KITTI odometry).
  monitor: auto
  mode: min
  save_top_k: 1
  filename: best-{epoch:03d}-{step:06d}
  auto_insert_metric_name: false
  # Save at the end of each validation, before last.ckpt records this callback's state (superdepth.callbacks.
  # LastCheckpoint); Lightning's default saves at the end of the training epoch when validation runs once per
  # epoch, after last.ckpt was written, so last.ckpt named a best file already deleted and a resume tested the
  # last weights instead.
  save_on_train_epoch_end: false
# Learning rate per epoch into the loggers (left out with logger=null).
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: epoch
# Shown with progress_bar=true; a run bounded by trainer.max_steps (max_epochs=-1) counts its steps.
progress_bar:
  _target_: superdepth.callbacks.StepProgressBar
  leave: true
# Off; callbacks=early_stopping turns it on (conf/callbacks/early_stopping.yaml).
early_stopping: null
