# Primary config of `python -m superdepth.train` (console script `superdepth-train`).
# Groups: paths, model, upsampler (disparity branches), resolution, data, trainer, logger, callbacks, experiment.
# Without an experiment this is the embedded default: the sub-pixel model on the synthetic world on CPU.
defaults:
  - _self_
  - paths: default
  - model: superdepth
  - upsampler: subpixel
  - resolution: 256x96
  - data: synthetic
  - trainer: cpu
  - logger: tensorboard
  - callbacks: default
  - experiment: null

# The run's name: its folder is <paths.runs_dir>/<experiment_name>/<date_time>; experiments set it.
experiment_name: default
# Seeds Python, NumPy and torch (and the data order, with data.seed), for reproducible runs.
seed: 42
# Resume this run: null | last (checkpoints/last.ckpt of hydra.run.dir) | a path to a .ckpt
ckpt_path: null
# A new run into a hydra.run.dir that holds a run (metrics.json, checkpoints) is refused; true removes that run's
# metrics.json, checkpoints/ and tensorboard/ first. (ckpt_path=last resumes it instead.)
overwrite: false
# Start a new stage from another run's weights (FA fine-tune, pose stage); the optimiser starts fresh.
init_from: null
# Also write checkpoints/last.ckpt every N optimiser steps (null: at every validation; a crash always writes it).
checkpoint_every_n_steps: null
# Show the training progress bar (epoch, step, loss); false for logs without it.
progress_bar: true
# Also evaluate the best constant-depth predictor on the test split (recorded in metrics.json).
report_baseline: true
# glibc malloc on Linux (superdepth.host_malloc): serve tensors up to 32 MiB from the heap and keep up to 2 GiB of
# freed memory between steps, instead of a fresh mmap per large tensor that the kernel zeroes again every step
# (docs/training.md has the measurement). null keeps glibc's defaults; ignored where the C library is not glibc.
host_malloc:
  mmap_threshold_mb: 32
  trim_threshold_mb: 2047
  top_pad_mb: 64

hydra:
  run:
    dir: ${paths.runs_dir}/${experiment_name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: ${paths.runs_dir}/multirun/${experiment_name}/${now:%Y-%m-%d_%H-%M-%S}
    # One folder per point, numbered; its .hydra/overrides.yaml and metrics.json say which point it is.
    subdir: ${hydra.job.num}
  job:
    chdir: false
