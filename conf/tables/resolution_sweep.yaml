# `make resolution-sweep` (experiments/resolution_sweep.py): the paper's Fig. 3, the baseline's metrics as
# the input resolution grows, as results/resolution_sweep.{md,tex,json,png}. The paper sweeps KITTI
# (1392x512 native) at 512x192 .. 2048x768; the default sweeps the synthetic world (640x192 native) at sizes
# this CPU trains in about half an hour in all: RESOLUTIONS="512x192 1024x384 1536x576 2048x768" for the
# paper's. The 256x96 point is the ablation table's baseline run, reused when it exists.
data: synthetic
resolutions: [192x64, 256x96, 384x128]
# null: the experiment's own (paper_baseline: resize-conv); e.g. subpixel for the SP model's sweep.
upsampler: null
experiment: paper_baseline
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
