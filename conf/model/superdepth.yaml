# SuperDepthModule: DispNet (+ optional flip augmentation) and, in the pose stage, PoseNet.
# Paper defaults (section 4 of the paper): Adam, lr 5e-4 halved every 40 epochs, lambda_1 = 0.1,
# lambda_2 = 0.01, alpha = 0.85; alpha_2 = 0.05 for the multi-view loss.
_target_: superdepth.system.SuperDepthModule
stage: stereo
flip_augmentation: false
eval_post_process: false
on_nonfinite: raise
log_images_every_n_steps: 250
channels_last: true
# torch.compile (inductor) of the depth net and the stereo loss when training starts: the first step takes the
# compile time (docs/training.md); without a C++ compiler (CPU) or triton (CUDA) the run stays eager, with a warning.
compile: false
# Pose stage only: train the pose net alone on the frozen depth net's disparity (fast iteration); false is the
# paper's joint optimisation of Eq. 3 and Eq. 8.
freeze_depth: false
# With freeze_depth: reuse the frozen net's disparity of each training sample from the first epoch on, held in
# host memory up to this many MiB (0: recompute every step). 96 KiB per sample and mirror state at 256x96: the
# synthetic pose data's 4910 triplets in both states take ~0.9 GiB. At 1024x384 it is 1.5 MiB each, so on KITTI
# the cache fills up and the samples beyond it are recomputed.
frozen_disparity_cache_mb: 2048

depth_net:
  _target_: superdepth.networks.dispnet.DispNet
  # The disparity branches at the 4 pyramid scales: the `upsampler` group (the paper's swap).
  disp_upsampler: ${upsampler}
  # The decoder's feature up-sampling stays Godard's resize-convolution.
  decoder_upsampler:
    _target_: superdepth.networks.upsamplers.ResizeConv
    _partial_: true
    kernel_size: 3
  disp_resolution: full
  num_scales: 4
  max_disparity: 0.3
  # Initial disparity (fraction of width, ~16 m on KITTI) instead of sigmoid(0) * 0.3 = 0.15. The paper does
  # not say how it initialises; with 0.15 (about 38 px at 256 wide, 5x the synthetic world's mean) every
  # run measured here collapsed to zero disparity within 30 steps under bf16 (lr 1e-4 and 5e-4), and made no
  # progress in 45 steps in fp32. null restores the plain sigmoid.
  initial_disparity: 0.02
  width_multiplier: 1.0
  # Recompute each encoder block's inner activation in the backward pass instead of keeping it (less memory, one
  # more encoder forward per step; same gradients): for the 2048x768 setting (docs/training.md has the figures).
  checkpoint_encoder: false
  # Recompute each disparity branch in the backward pass, keeping only its input: the full-resolution branches'
  # hidden maps are most of the network's activations (docs/training.md has the figures).
  checkpoint_disparity_branches: false

stereo_loss:
  _target_: superdepth.losses.objectives.StereoLoss
  alpha: 0.85
  smoothness_weight: 0.1
  occlusion_weight: 0.01
  num_scales: null
  full_resolution: false
  direction: right_to_left
  # Recompute each level's photometric error maps (SSIM, L1) in the backward pass instead of keeping them: the same
  # gradients, less activation memory (docs/training.md has the figures).
  recompute_photometric: false

pose_net: null
multiview_loss: null

optimizer:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 5.0e-4
  # Fused Adam: about 3.6x faster optimiser steps than foreach on this CPU (measured, 10 M params).
  fused: true

scheduler:
  _target_: torch.optim.lr_scheduler.StepLR
  _partial_: true
  step_size: 40
  gamma: 0.5

metrics:
  min_depth: 1.0e-3
  max_depth: 80.0
  crop: garg
  median_scaling: false
