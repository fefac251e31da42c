# The synthetic driving world in the KITTI raw layout: the default data, needing no download.
# prepare_data renders it into the cache folder on first use (a few minutes at the default size) and reuses
# it after; the folder name carries the world's parameters, so changing one renders a new world beside it.
# Cache: $SUPERDEPTH_CACHE if set (CI: point it at a cached folder), else ~/.cache/superdepth.
_target_: superdepth.data.datamodule.KittiDataModule
layout: raw
world:
  drives: 10
  frames: 40
  width: 640
  height: 192
  seed: 0
  progress: true
  # Render processes; the output is byte-identical for any count.
  workers: 2
  # Also render odometry_drives long drives of odometry_frames frames (use data=synthetic_odometry or
  # synthetic_eigen for the pose stage: their folder name carries both numbers; this one's does not, and a world
  # refuses a different value).
  odometry: false
  odometry_drives: 4
  odometry_frames: 1550
world_root: ${oc.env:SUPERDEPTH_CACHE,${oc.env:HOME,.}/.cache/superdepth}/synthetic_v1/${.world.width}x${.world.height}_${.world.drives}x${.world.frames}_seed${.world.seed}_odometry-${.world.odometry}
root: ${.world_root}/raw
split_dir: ${.world_root}/splits/synthetic
train_split: train_files.txt
val_split: val_files.txt
test_split: test_files.txt
predict_split: null
# Training resolution: the composed config's resolution group; the number is the fallback without one.
height: ${oc.select:resolution.height,192}
width: ${oc.select:resolution.width,640}
batch_size: 8
eval_batch_size: null
num_workers: 4
pin_memory: true
persistent_workers: true
context_offsets: []
test_context_offsets: []
context_stereo: false
edge_policy: drop
# Ground truth of val / test: velodyne (the KITTI protocol), dense_png, or an .npz from superdepth-export-gt.
gt: velodyne
vel_depth: true
dense_gt_root: null
augment:
  flip_probability: 0.5
  # swap: mirror and swap the stereo pair (the stereo loss's flip); mirror: mirror only, for the pose stage with
  # model.freeze_depth=true (no stereo loss; two images fewer to decode per triplet).
  flip_mode: swap
  colour:
    probability: 0.5
    gamma: [0.8, 1.2]
    brightness: [0.5, 2.0]
    colour: [0.8, 1.2]
seed: 0
validate: true
# Decoded, resized training / validation views kept per loading process, MiB (each loader worker its own;
# persistent workers keep them across epochs); 0: decode every image each time. Samples are identical either way.
view_cache_mb: 0
