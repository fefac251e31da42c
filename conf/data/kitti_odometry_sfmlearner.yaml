# KITTI odometry with the odometry layout's own split (SfMLearner, Zhou et al. 2017, and common practice since):
# train the pose stage on sequences 00-08, test it on 09 and 10. An alternative to the paper's protocol
# (data=kitti_odometry: train 01 02 06 08 09 10, test 00 03 04 05 07, both stages trained on kitti_eigen):
# here the pose stage trains on this config itself (make odometry-table DATA=kitti_odometry_sfmlearner), and
# its Train / Test averages are not comparable with the paper's.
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
# Validation (the self-supervised val/loss, no labels needed) on sequence 11, the first of the benchmark's
# sequences without public poses (images and calibration are in the standard archives): neither a test
# sequence (09, 10), nor a train one, so the best checkpoint is picked on drives it has not trained on.
# Without sequence 11 training stops with "odometry sequence images not found: <root>/sequences/11/image_2":
# give data.val_sequences=[08] (a train sequence) then.
val_sequences: ["11"]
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
