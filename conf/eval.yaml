# `python -m superdepth.evaluate checkpoint=PATH` (console script superdepth-eval). Eigen protocol,
# Eigen et al., NIPS 2014. Without a data= choice the checkpoint's own data config (and test split) is used.
# task=odometry: KITTI odometry protocol (Geiger et al., CVPR 2012) of a pose-stage checkpoint, or of
# predictions=FOLDER holding XX.txt poses files; needs odometry-layout data (data=kitti_odometry or
# data=synthetic_odometry, or the checkpoint's own data config when it is one).
defaults:
  - _self_
  - paths: default
  - optional data: null
  - override hydra/job_logging: stdout

# depth | odometry
task: depth
# The model to score: a training checkpoint (.ckpt) or a weights file (.safetensors, needs data=).
checkpoint: null
# Instead of a checkpoint: precomputed maps in split order, any resolution: .npz with keys depth_00000 ..., or one
# (N, H, W) / (N, 1, H, W) array in a .npy (monodepth2's --save_pred_disps file) or a single-array .npz;
# for task=odometry a folder of KITTI poses files XX.txt (camera 0, 12 numbers per line, one per frame).
predictions: null
# depth (metres) or disparity (inverse depth up to a scale); null: depth_00000 ... keys depth, a stacked array disparity
predictions_kind: null
# predictions= only: depth *= this (after 1 / disparity), monodepth2's --pred_depth_scale_factor (5.4: its stereo
# models); null: 1, but disparity then needs an alignment (a disparity has no metric scale of its own).
pred_depth_scale: null
# The row name in depth_metrics.md / odometry_table.md.
name: model
# garg (Garg et al., ECCV 2016, the paper's), eigen (Eigen et al., NIPS 2014) or null: where pixels count; auto:
# garg for the KITTI layouts, null for data=stereo_folder (those crops are KITTI's image regions).
crop: auto
# Ground truth outside (min_depth, max_depth) metres is not scored; predictions are clamped to that range (80 m, or
# 50 m as some tables).
min_depth: 1.0e-3
max_depth: 80.0
# Per-image alignment to the GT on the valid pixels: none, median, lsq_scale or lsq_scale_shift (least squares in
# inverse depth, Ranftl et al., MiDaS, TPAMI 2020). median_scaling=true is alignment=median.
alignment: none
# Scale each prediction by median(gt) / median(pred) (monocular models); alignment=median.
median_scaling: false
# Godard's test-time flip post-processing of the checkpoint's predictions.
post_process: false
# checkpoint= only: the stereo baseline (metres) that turns disparity into depth, z = f B / d. null: each drive's
# calibrated baseline (P_rect_02 / P_rect_03; 0.5327 m on KITTI's 2011_09_26). 0.54: KITTI's nominal rig distance,
# which the evaluation code of Godard et al. (CVPR 2017) and monodepth2 (its 5.4 factor) assume: their depth scale.
stereo_baseline_m: null
# task=depth: the split scored, test (the paper's tables) or val (the split training selects checkpoints by, to
# compare with the run's val/abs_rel; no model should be tuned on test).
split: test
# Test images per batch.
batch_size: 4
# null: cuda when available, else cpu.
device: null
# Data loader worker processes.
num_workers: 2
# Show progress on the console.
progress_bar: true
# Where the results are written (depth_metrics.json / .md, or the odometry files).
output_dir: eval
# task=depth: also write depth_per_image.csv, every test image's seven errors (split order: index, drive, frame,
# camera), to find the images a model fails on; the means of depth_metrics.json are its column means.
per_image: false

# task=odometry only.
# Sequences to score, e.g. ["09", "10"]; null: the data config's train_sequences then test_sequences.
# The role (train / test averages of Table 2) comes from membership in those lists.
sequences: null
# Trajectory alignment before the ATE: none (the pose stage is metric), scale, se3 or sim3. t_rel / r_rel
# never align (devkit).
align: none
# Devkit segments (metres) and the stride of their start frames; a sequence no longer than the shortest
# segment gets t_rel / r_rel null (its ATE is still computed).
segment_lengths: [100, 200, 300, 400, 500, 600, 700, 800]
segment_step: 10
# Snippet ATE (SfMLearner, Zhou et al., CVPR 2017): every window of this many consecutive frames of the chained
# trajectory, relative to its first frame, with its own least-squares scale; the mean over windows (5: the
# protocol of SfMLearner and monodepth2 on sequences 09 / 10). null: not computed.
snippet_length: 5
# Write plots/XX.png (top-down trajectory, prediction vs ground truth).
plots: true

# Hydra runs in the current folder (it would create hydra.run.dir before any check) and logs to the console only;
# the command checks output_dir, creates it when it writes its results, and copies its log into
# <output_dir>/evaluate.log, in Hydra's job-log format.
hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
  job_logging:
    formatters:
      simple:
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
