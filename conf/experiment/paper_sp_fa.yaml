# @package _global_
# "Ours-SP + FA": the flip-augmentation fine-tune of the sub-pixel model (init_from=<paper_sp checkpoint>).
defaults:
  - paper_fa
  - override /upsampler: subpixel

experiment_name: paper_sp_fa
