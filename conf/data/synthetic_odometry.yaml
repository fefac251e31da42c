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
_target_: superdepth.data.datamodule.KittiDataModule
layout: odometry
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
# odometry_frames is not part of the world's own folder name pattern (data=synthetic), and ensure_world refuses
# a folder rendered with another value, so it is in the name here: different lengths never collide.
world_root: ${oc.env:SUPERDEPTH_CACHE,${oc.env:HOME,.}/.cache/superdepth}/synthetic_v1/${.world.width}x${.world.height}_${.world.drives}x${.world.frames}_seed${.world.seed}_odometry-${.world.odometry}-${.world.odometry_drives}x${.world.odometry_frames}
root: ${.world_root}/odometry
split_dir: null
train_split: null
val_split: null
test_split: null
predict_split: null
train_sequences: ["10", "11", "12"]
# The odometry layout has no depth ground truth, so validation scores the self-supervised loss (val/loss) and
# picks the best checkpoint by it; drive 07 is the depth world's val drive, seen by neither stage's training.
val_sequences: ["07"]
test_sequences: ["13"]
# Training resolution: the composed config's resolution group; the number is the fallback without one.
height: ${oc.select:resolution.height,192}
width: ${oc.select:resolution.width,640}
batch_size: 8
eval_batch_size: null
num_workers: 4
pin_memory: true
persistent_workers: true
# The pose stage: the target with its previous and next frame; test snippets are (t, t+1) pairs
# (task=odometry itself feeds the pose net the snippets it was trained on, the checkpoint's context_offsets).
context_offsets: [-1, 1]
test_context_offsets: [1]
context_stereo: false
edge_policy: drop
# The odometry layout has no depth ground truth (KittiOdometryDataset refuses gt).
gt: null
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
