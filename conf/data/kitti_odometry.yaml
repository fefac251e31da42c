# KITTI odometry (docs/kitti.md) with the roles of the paper's Table 2: the evaluation data of the pose
# stage. The paper trains both stages on data=kitti_eigen, whose Eigen train split contains the raw drives of
# odometry sequences 01, 02, 06, 08, 09 and 10 (the Train rows of Table 2); 00, 03, 04, 05 and 07 are the
# paper's Test rows. So `superdepth-eval task=odometry data=kitti_odometry` of a pose stage
# trained on kitti_eigen scores all of 00-10 with these roles (make odometry-table DATA=kitti_odometry).
# The odometry layout's own split (SfMLearner's: train 00-08, test 09-10) is data=kitti_odometry_sfmlearner;
# the two differ in which sequences are test sequences, so never compare their averages.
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
train_sequences: ["01", "02", "06", "08", "09", "10"]
# Only for training the pose stage on this config directly (not the paper's protocol, which trains on
# kitti_eigen and validates on its Eigen val split): every sequence with ground truth has a role, so validation
# (the self-supervised val/loss, no labels needed) uses sequence 11, the first of the benchmark's sequences
# without public poses (images and calibration are in the standard archives), in neither role here.
# Without sequence 11 training stops with "odometry sequence images not found: <root>/sequences/11/image_2":
# give data.val_sequences=[10] (a train sequence) then.
val_sequences: ["11"]
test_sequences: ["00", "03", "04", "05", "07"]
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
