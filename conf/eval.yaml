# `python -m superdepth.evaluate checkpoint=PATH` (console script superdepth-eval). Eigen protocol,
# REFERENCE.md section 1. Without a data= choice the checkpoint's own data config (and test split) is used.
defaults:
  - _self_
  - optional data: null

task: depth
checkpoint: null
# Instead of a checkpoint: precomputed depth maps (metres), .npz with keys depth_00000 ... in split order.
predictions: null
name: model
crop: garg
min_depth: 1.0e-3
max_depth: 80.0
median_scaling: false
post_process: false
batch_size: 4
num_workers: 2
progress_bar: true
output_dir: eval

hydra:
  run:
    dir: ${output_dir}
  output_subdir: null
  job:
    chdir: false
