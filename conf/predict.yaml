# `python -m superdepth.predict checkpoint=PATH input=IMAGES_OR_VIDEOS` (console script superdepth-predict).
checkpoint: ???
# An image or video file, a folder of images and videos, or a glob pattern (quote it: input='photos/*.jpg').
# Videos (.mp4 .avi .mov .mkv .webm, or any file FFmpeg opens when named explicitly) are decoded frame by frame;
# frame i of clip.mp4 is written as <output_dir>/clip/clip_<i:06d>_disp.png (and _depth.npy, .ply).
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
# Videos: predict every n-th frame (i counts all frames, so every_n_frames=2 writes 000000, 000002, ...),
# at most max_frames of them per video (null: all).
every_n_frames: 1
max_frames: null
# Also encode each video's colour-mapped disparity as <output_dir>/<clip>_disp.mp4 (h264, else mpeg4) at the
# source frame rate / every_n_frames. Per-frame colour ranges flicker; set disp_range for a steady video.
video_out: false
# Godard's test-time flip post-processing (a no-op for a model trained with flip augmentation).
post_process: false
progress_bar: true

hydra:
  run:
    dir: ${output_dir}
  output_subdir: null
  job:
    chdir: false
