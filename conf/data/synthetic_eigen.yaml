# The synthetic world's counterpart of data=kitti_eigen for the pose stage (the paper's protocol): the world with
# its long drives (the same folder as data=synthetic_odometry), read in the KITTI raw layout. As KITTI's Eigen
# train split contains the drives of odometry sequences 01, 02, 06, 08, 09 and 10, this world's train split holds
# the depth train drives and the long drives 10, 11 and 12 (odometry sequences 10-12); long drive 13 is in no raw
# split and stays the held-out odometry test sequence (task=odometry with data=synthetic_odometry marks the roles).
# Validation: the depth val drive with its lidar ground truth; test: the depth test drives.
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
  odometry: true
  # Long drives: all but the last join the raw train split (odometry sequences 10-12), the last (13) is held out.
  odometry_drives: 4
  odometry_frames: 1550
# The same folder as data=synthetic_odometry: keep the two patterns equal.
world_root: ${oc.env:SUPERDEPTH_CACHE,${oc.env:HOME,.}/.cache/superdepth}/synthetic_v1/${.world.width}x${.world.height}_${.world.drives}x${.world.frames}_seed${.world.seed}_odometry-${.world.odometry}-${.world.odometry_drives}x${.world.odometry_frames}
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
# The pose stage (experiment=paper_pose) sets context_offsets [-1, 1].
context_offsets: []
test_context_offsets: []
context_stereo: false
edge_policy: drop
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
