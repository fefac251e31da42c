# @package _global_
# The paper's baseline ("Ours"): Godard's DispNet with resize-convolution disparity branches at 1024x384,
# 200 epochs, batch 8, Adam 5e-4 halved every 40 epochs. Data and trainer are chosen on the command line,
# e.g. `experiment=paper_baseline data=kitti_eigen data.root=/data/kitti trainer=ddp_8xv100`.
defaults:
  - override /upsampler: resize_conv
  - override /resolution: 1024x384

experiment_name: paper_baseline

trainer:
  max_epochs: 200
  max_steps: -1

data:
  batch_size: 8
