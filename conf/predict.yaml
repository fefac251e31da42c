# `python -m superdepth.predict checkpoint=PATH input=IMAGES` (console script superdepth-predict).
checkpoint: ???
# An image file, a folder of images, or a glob pattern (quote it: input='photos/*.jpg').
input: ???
output_dir: predictions
batch_size: 4
# null: cuda when available, else cpu.
device: null
colormap: magma
# null: per-image colour range; [lo, hi] (fraction of width): the same colours for every image.
disp_range: null
# Depth needs a focal length and baseline: the checkpoint's training calibration unless given here
# (focal_px at the input image width, baseline_m in metres).
focal_px: null
baseline_m: null
point_cloud: false
# Godard's test-time flip post-processing (a no-op for a model trained with flip augmentation).
post_process: false
progress_bar: true

hydra:
  run:
    dir: ${output_dir}
  output_subdir: null
  job:
    chdir: false
