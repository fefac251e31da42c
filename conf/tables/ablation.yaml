# `make ablation-table` (experiments/ablation_table.py): the four variants of the paper's Table 1, trained
# (or reused) and evaluated with one protocol into results/ablation.{md,tex,json}.
# The Makefile's DATA / RES / TRAINER replace data / resolution / trainer; ARGS are Hydra overrides added to
# every training run (and replace the driver's own for the same key, e.g. ARGS="resolution=128x64").
data: synthetic
resolution: 256x96
trainer: cpu
# auto | cpu | paper (conf/tables/schedules.yaml)
schedule: auto
# Every variant once per seed (seed=S; a fine-tune starts from its base variant's run of the same seed); the table
# shows mean ± std. The published table's seeds; --seeds / SEEDS="0 1" replace the list, [] trains once with the
# experiment's own seed.
seeds: [0, 1, 2]
# Runs are folders <runs_dir>/<experiment>-<hash of its overrides>, shared with the other table drivers.
runs_dir: runs/tables
# The published tables (written with --publish; make publishes the default setting only). Without --publish the
# tables go to <runs_dir>/ablation.*, beside the runs.
output: results/ablation
# Eigen et al., NIPS 2014: Garg crop, 80 m cap, metric scale from the stereo baseline (no median scaling).
evaluation:
  crop: garg
  min_depth: 1.0e-3
  max_depth: 80.0
  median_scaling: false
  post_process: false
  # null: each drive's calibrated baseline; 0.54: the nominal one of Godard's and monodepth2's evaluation code
  stereo_baseline_m: null
# The Dataset column: data choice -> the paper's abbreviation.
dataset_labels: {synthetic: Synth, kitti_eigen: K, kitti_odometry: K}
# stage picks the schedule; init_from names the variant whose best checkpoint the fine-tune starts from.
variants:
  - {key: godard_fullres, label: Godard + full-res loss, experiment: paper_godard_fullres, stage: stereo}
  - {key: baseline, label: Ours, experiment: paper_baseline, stage: stereo}
  - {key: sp, label: Ours-SP, experiment: paper_sp, stage: stereo}
  - {key: fa, label: Ours-FA, experiment: paper_fa, stage: finetune, init_from: baseline}
  - {key: sp_fa, label: Ours-SP+FA, experiment: paper_sp_fa, stage: finetune, init_from: sp}
# The paper's Table 1 beside the measured one (<output>.md, "Against the paper"): each row's numbers and which of the
# paper's orderings the measurement reproduces (superdepth.tables.paper_comparison). Rows by variant key; a variant
# without numbers is left out of the comparison; paper: null leaves it out altogether. The paper's Ours rows are at
# 1024x384 on KITTI; its Godard row (Godard et al. 2018, arXiv, stereo) is at 640x192 and stands here beside the
# monodepth2-style Godard + full-res loss row.
paper:
  source: "Pillai, Ambrus, Gaidon, SuperDepth, ICRA 2019, Table I (KITTI Eigen test split, 80 m cap, stereo training)"
  rows:
    godard_fullres: {abs_rel: 0.115, sq_rel: 1.010, rmse: 5.164, rmse_log: 0.212, a1: 0.858, a2: 0.946, a3: 0.974}
    baseline: {abs_rel: 0.116, sq_rel: 0.935, rmse: 5.158, rmse_log: 0.210, a1: 0.842, a2: 0.945, a3: 0.977}
    sp: {abs_rel: 0.112, sq_rel: 0.880, rmse: 4.959, rmse_log: 0.207, a1: 0.850, a2: 0.947, a3: 0.977}
    fa: {abs_rel: 0.115, sq_rel: 0.922, rmse: 5.031, rmse_log: 0.206, a1: 0.850, a2: 0.948, a3: 0.978}
    sp_fa: {abs_rel: 0.112, sq_rel: 0.875, rmse: 4.958, rmse_log: 0.207, a1: 0.852, a2: 0.947, a3: 0.977}
