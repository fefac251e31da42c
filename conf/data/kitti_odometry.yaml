# KITTI odometry (README, "Using KITTI"): train on sequences 00-08, evaluate the pose network on 09 and 10.
# root holds sequences/ and poses/ (the archives' dataset/ folder); defaults to $KITTI_ODOMETRY.
_target_: superdepth.data.datamodule.KittiDataModule
layout: odometry
world: null
world_root: null
root: ${oc.env:KITTI_ODOMETRY,data/kitti_odometry}
split_dir: null
train_split: null
val_split: null
test_split: null
predict_split: null
train_sequences: ["00", "01", "02", "03", "04", "05", "06", "07", "08"]
val_sequences: ["09"]
test_sequences: ["09", "10"]
# Training resolution: the composed config's resolution group; the number is the fallback without one.
height: ${oc.select:resolution.height,384}
width: ${oc.select:resolution.width,1024}
batch_size: 8
eval_batch_size: null
num_workers: 8
pin_memory: true
persistent_workers: true
# The pose stage: the target with its previous and next frame; test snippets are (t, t+1) pairs.
context_offsets: [-1, 1]
test_context_offsets: [1]
context_stereo: false
edge_policy: drop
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
