# @package _global_
# The embedded default (`make train`): the sub-pixel model on the synthetic world, on this kind of
# 2-core CPU machine, in about a quarter of an hour including the first rendering of the world.
defaults:
  - override /upsampler: subpixel
  - override /resolution: 256x96
  - override /data: synthetic
  - override /trainer: cpu

experiment_name: quick

trainer:
  max_epochs: -1
  max_steps: 800
  check_val_every_n_epoch: 4
  log_every_n_steps: 10

data:
  batch_size: 8
  num_workers: 2

model:
  log_images_every_n_steps: 100
