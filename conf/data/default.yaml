# What every data config shares: each one starts from this file (`defaults: [default]`, or a sibling that does)
# and sets what differs. The keys are the arguments of superdepth.data.datamodule.KittiDataModule, whose docstring
# says what each one means; the values here are KITTI's raw layout with the Eigen splits at the paper's size.
_target_: superdepth.data.datamodule.KittiDataModule
# raw (split files in the common format), odometry (sequences or odometry splits) or stereo_folder (your own
# rectified stereo recording, conf/data/stereo_folder.yaml).
layout: raw
# The synthetic world's settings (keyword arguments of ensure_world) and the folder it is rendered into: none here.
world: null
world_root: null
root: ???
split_dir: null
# Split files in split_dir; null disables a stage. predict_split null: the test split.
train_split: train_files.txt
val_split: val_files.txt
test_split: test_files.txt
predict_split: null
# Training resolution: the composed config's resolution group; the number is the fallback without one.
height: ${oc.select:resolution.height,384}
width: ${oc.select:resolution.width,1024}
# The total training batch over all processes (each of W DDP processes loads batch_size / W; W must divide it).
# eval_batch_size: per process, for val / test / predict; null: batch_size.
batch_size: 8
eval_batch_size: null
num_workers: 8
pin_memory: true
persistent_workers: true
# Temporal context of training / validation samples (the pose stage sets [-1, 1]) and of test / predict samples.
context_offsets: []
test_context_offsets: []
# Also load the stereo partner of every context frame (forced on by flips in swap mode with context).
context_stereo: false
# Samples whose context frames fall outside their drive: drop (counted in the log) or clamp.
edge_policy: drop
# Ground truth of val / test: velodyne (standard Eigen protocol), dense_png (depth benchmark, with
# dense_gt_root), the gt_depths.npz written by superdepth-export-gt (then used for the test split), or null.
gt: velodyne
# velodyne: the point's velodyne x as depth (the standard export) or camera z (false).
vel_depth: true
dense_gt_root: null
augment:
  flip_probability: 0.5
  # swap: mirror and swap the stereo pair (the stereo loss's flip); mirror: mirror only, for the pose stage with
  # model.freeze_depth=true (no stereo loss; two images fewer to decode per triplet).
  flip_mode: swap
  # Godard et al.'s colour augmentation, one draw per sample for all its views; null: none.
  colour:
    probability: 0.5
    gamma: [0.8, 1.2]
    brightness: [0.5, 2.0]
    colour: [0.8, 1.2]
# Base seed of the loader generators (offset by the global rank).
seed: 0
# Check every referenced file when the datasets are built (one error listing all missing ones).
validate: true
# Decoded, resized training / validation views kept per loading process, MiB (each loader worker its own;
# persistent workers keep them across epochs); 0: decode every image each time. Samples are identical either way.
view_cache_mb: 0
# Read training / validation images from copies pre-resized to height x width on disk instead of decoding the
# full-size files (docs/data_loading.md): prepare_data makes them once, with a progress bar; a source whose byte
# size or mtime changes is re-made. Samples are identical either way; the disk holds 3 x width x height bytes per
# image (1.2 MB at 1024x384).
resized_cache: false
# The folder of those copies: one folder per data root and resolution inside it.
resized_cache_dir: ${paths.cache_dir}/resized_images
