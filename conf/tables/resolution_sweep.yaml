# `make resolution-sweep` (experiments/resolution_sweep.py): the paper's Fig. 3, the depth metrics as the input
# resolution grows, as results/resolution_sweep.{md,tex,json,png} (+ _curves.png, the learning curves).
# The paper sweeps its baseline on KITTI (1392x512 native) at 512x192 .. 2048x768. The default sweeps the paper's
# baseline (Godard's DispNet with the full-resolution loss) and Ours-SP on the synthetic world rendered at
# 1280x384 (data=synthetic_hires), at three sizes spanning a factor 4 in width, all below the world's own size,
# each trained for the same number of epochs (schedule stage `sweep`, conf/tables/schedules.yaml) with 2 seeds.
# The sizes are 4:1 (DispNet takes multiples of 32 only; a 3.33:1 ladder spanning 4x is 320x96 .. 1280x384, about
# 8 h on the CPU machine: RESOLUTIONS="320x96 640x192 1280x384"). RESOLUTIONS="512x192 1024x384 1536x576
# 2048x768" DATA=kitti_eigen TRAINER=ddp_8xv100 for the paper's.
data: synthetic_hires
resolutions: [128x32, 256x64, 512x128]
# The models swept, each at every resolution: key, label (the table's Model column), experiment (conf/experiment).
# --experiment E (with --upsampler U) sweeps that one experiment instead.
models:
  - {key: godard_fullres, label: Godard + full-res loss, experiment: paper_godard_fullres}
  - {key: sp, label: Ours-SP, experiment: paper_sp}
experiment: null
# null: the experiment's own; e.g. subpixel for a sweep of --experiment paper_baseline with the SP branch.
upsampler: null
# Every run once per seed (seed=S); the table shows mean ± std. --seeds replaces the list; [] trains once with the
# experiment's own seed.
seeds: [0, 1]
trainer: cpu
schedule: auto
runs_dir: runs/tables
# The published tables (written with --publish; make publishes the default setting only). Without --publish the
# tables go to <runs_dir>/resolution_sweep.*, beside the runs.
output: results/resolution_sweep
evaluation:
  crop: garg
  min_depth: 1.0e-3
  max_depth: 80.0
  median_scaling: false
  post_process: false
  # null: each drive's calibrated baseline; 0.54: the nominal one of Godard's and monodepth2's evaluation code
  stereo_baseline_m: null
