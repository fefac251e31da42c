# `python -m superdepth.predict checkpoint=PATH input=IMAGES_OR_VIDEOS` (console script superdepth-predict).
# checkpoint: a training checkpoint (.ckpt) or a weights file (.safetensors, superdepth-export formats=[weights]).
defaults:
  - override hydra/job_logging: stdout
  - _self_

# The model: a training checkpoint (.ckpt) or a weights file (.safetensors); required.
checkpoint: ???
# An image or video file, a folder of images and videos, or a glob pattern (quote it: input='photos/*.jpg').
# Videos (.mp4 .avi .mov .mkv .webm, or any file FFmpeg opens when named explicitly) are decoded frame by frame;
# frame i of clip.mp4 is written as <output_dir>/clip/clip_<i:06d>_disp.png (and _depth.npy, .ply).
input: ???
# Outputs keep the inputs' paths relative to the folder (or the glob's base) that input= names, without the suffix:
# input='shots/*/frame.png' writes <output_dir>/a/frame_disp.png and b/frame_disp.png. Two inputs that would share
# an output name (frame.png and frame.jpg side by side) are refused before anything is done.
output_dir: predictions
# Images (and video frames) per network batch.
batch_size: 4
# null: cuda when available, else cpu.
device: null
# Colour map of the _disp.png images (any matplotlib name).
colormap: magma
# null: per-image colour range; [lo, hi] (fraction of width): the same colours for every image.
disp_range: null
# Depth needs a focal length and baseline: the checkpoint's training calibration unless given here
# (focal_px at the input image width, baseline_m in metres).
focal_px: null
# Stereo baseline in metres for metric depth; null: the training calibration's.
baseline_m: null
# Your camera's calib.yaml (docs/stereo_cameras.md: fx fy cx cy or K, baseline; scaled to the input where it
# states width / height) instead of focal_px, baseline_m and principal_point.
calib: null
# The point cloud's principal point [cx, cy] (pixels at the input size); null: the training camera's, scaled
# (with focal_px given: the image centre, since another camera's is not the training one's).
principal_point: null
# Also write <name>.ply, the coloured point cloud of the depth (needs a focal length and baseline).
point_cloud: false
# stretch: resize to the network's training size as in training (another aspect ratio is stretched, and reported);
# native: run at the image's own size, padded to multiples of 32 (slower for large images).
resize: stretch
# Videos: predict every n-th frame (i counts all frames, so every_n_frames=2 writes 000000, 000002, ...),
# at most max_frames of them per video (null: all).
every_n_frames: 1
# At most this many predicted frames per video; null: all.
max_frames: null
# Also encode each video's colour-mapped disparity as <output_dir>/<clip>_disp.mp4 (h264, else mpeg4) at the
# source frame rate / every_n_frames. Per-frame colour ranges flicker; set disp_range for a steady video.
video_out: false
# "32": float32 inference; "bf16": bfloat16 autocast, about twice as fast on CPUs with bf16 units and recent GPUs
# (maps within 1 % of float32; docs/prediction_and_export.md).
precision: "32"
# torch.compile the depth net (inductor): each new input size compiles once (minutes on a small CPU), then runs
# faster; eager with a warning where no C++ compiler (CPU) or triton (CUDA) is present.
compile: false
# Godard's test-time flip post-processing (a no-op for a model trained with flip augmentation).
post_process: false
# Show progress (inputs and video frames) on the console.
progress_bar: true

# Hydra creates its run dir and opens its job log file (<run dir>/<job name>.log) before predict's code runs, so
# with run.dir=${output_dir} an invalid configuration still left an output folder and a predict.log behind, and an
# output_dir that is a file failed inside Hydra with a traceback. Hydra therefore gets the current folder (which
# exists) and logs to the console only; predict checks the configuration, then creates output_dir and writes
# <output_dir>/predict.log itself, in the same format.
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
