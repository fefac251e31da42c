# The synthetic driving world in the KITTI odometry layout: the evaluation data of the pose stage (task=odometry,
# make odometry-table) without KITTI, and an alternative training data (the pose stage on odometry sequences).
# The same depth drives as data=synthetic (640x192, 10 depth drives x 40 frames, seed 0: a stereo checkpoint trained
# there fits) plus odometry_drives long drives of odometry_frames frames. Every drive is an odometry sequence,
# numbered by its drive index: 00-06 the depth train drives, 07 val, 08-09 test (~37 m each, 40 frames), 10-13 the
# long ones. The long drives (generator 1.3) drive like a car in town: 0-15 m/s, stops of 2-5 s, turns at junctions;
# at 1550 frames each is about 1 km or more (seed 0: 10-13 are 1123, 1122, 1067 and 1019 m), so every devkit
# segment length of 100 ... 800 m exists on each.
# Roles (Table 2): train 10, 11, 12 (the pose stage's data=synthetic_eigen holds them, as KITTI's Eigen train split
# holds the paper's train sequences), test 13 (held out from both stages). Trained on this config directly, the
# pose net trains on 10-12 and validates on drive 07. The 37 m depth drives are left out on purpose: they are
# shorter than the shortest segment, so they would have no t_rel / r_rel.
# Rendering (measured, docs/odometry.md): the long drives dominate, about 0.13 s per frame with 2 processes.
defaults:
  - synthetic_eigen
  - _self_

layout: odometry
# The same world folder as data=synthetic_eigen (inherited: world and world_root), read in the odometry layout.
root: ${.world_root}/odometry
split_dir: null
train_split: null
val_split: null
test_split: null
train_sequences: ["10", "11", "12"]
val_sequences: ["07"]
test_sequences: ["13"]
context_offsets: [-1, 1]
test_context_offsets: [1]
gt: null
