# The synthetic driving world in the KITTI odometry layout: the pose stage and task=odometry without KITTI.
# The same world as data=synthetic (640x192, 10 depth drives x 40 frames, seed 0: a stereo checkpoint trained
# there fits) plus 2 long drives of odometry_frames frames. Every drive is an odometry sequence, numbered by its
# drive index: 00-06 the depth train drives, 07 val, 08-09 test (~37 m each, 40 frames), 10 and 11 the long ones.
# Lengths of the long drives (seed 0): 150 frames 139 / 113 m, 300: 263 / 243 m, 600: 521 / 480 m,
# 1200: 1043 / 993 m. The devkit's t_rel / r_rel use segments of 100 ... 800 m, so 1200 frames (the default)
# are needed for every segment length, and at least ~150 for the 100 m one.
# Sequences: the pose net trains on long drive 10, validates on drive 07 and is tested on the held-out long drive 11 (the Train /
# Test rows of Table 2). The 37 m depth drives are left out on purpose: they are shorter than the shortest
# segment, so they would have no t_rel / r_rel, and the depth net has already seen them in the stereo stage.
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
  odometry_frames: 1200
# odometry_frames is not part of the world's own folder name pattern (data=synthetic), and ensure_world refuses
# a folder rendered with another value, so it is in the name here: different lengths never collide.
world_root: ${oc.env:SUPERDEPTH_CACHE,${oc.env:HOME,.}/.cache/superdepth}/synthetic_v1/${.world.width}x${.world.height}_${.world.drives}x${.world.frames}_seed${.world.seed}_odometry-${.world.odometry}-${.world.odometry_frames}
root: ${.world_root}/odometry
split_dir: null
train_split: null
val_split: null
test_split: null
predict_split: null
train_sequences: ["10"]
# The odometry layout has no depth ground truth, so validation scores the self-supervised loss (val/loss) and
# picks the best checkpoint by it; drive 07 is the depth world's val drive, seen by neither stage's training.
val_sequences: ["07"]
test_sequences: ["11"]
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
  colour:
    probability: 0.5
    gamma: [0.8, 1.2]
    brightness: [0.5, 2.0]
    colour: [0.8, 1.2]
seed: 0
validate: true
