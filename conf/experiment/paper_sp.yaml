# @package _global_
# "Ours-SP": the baseline with the sub-pixel convolution branch (32, 32, 32, 16, PixelShuffle) at each of
# the 4 pyramid scales, super-resolving every scale's disparity to 1024x384.
defaults:
  - paper_baseline
  - override /upsampler: subpixel

experiment_name: paper_sp
