# KITTI raw with the Eigen splits (docs/kitti.md). The project ships no split files: put the
# standard ones into split_dir. root / split_dir default to $KITTI_RAW / $KITTI_SPLITS.
_target_: superdepth.data.datamodule.KittiDataModule
layout: raw
world: null
world_root: null
root: ${oc.env:KITTI_RAW,data/kitti_raw}
split_dir: ${oc.env:KITTI_SPLITS,data/splits/eigen}
train_split: train_files.txt
val_split: val_files.txt
test_split: test_files.txt
predict_split: null
# Training resolution: the composed config's resolution group; the number is the fallback without one.
height: ${oc.select:resolution.height,384}
width: ${oc.select:resolution.width,1024}
batch_size: 8
eval_batch_size: null
num_workers: 8
pin_memory: true
persistent_workers: true
context_offsets: []
test_context_offsets: []
context_stereo: false
edge_policy: drop
# Ground truth of val / test: velodyne (standard Eigen protocol), dense_png (depth benchmark, with
# dense_gt_root), or the gt_depths.npz written by superdepth-export-gt (then used for the test split).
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
