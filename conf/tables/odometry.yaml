# `make odometry-table` (experiments/odometry_table.py): the paper's Table 2. Three stages, three data choices:
# 1. the sub-pixel stereo model (stereo_experiment) on `stereo_data` (reused from the ablation table when it
#    exists: the same run as its Ours-SP);
# 2. the pose stage (pose_experiment) fine-tuned from it on `pose_data`;
# 3. task=odometry of the pose stage on `data`, the evaluation data in the odometry layout, whose
#    train_sequences / test_sequences are the Train / Test rows: per sequence t_rel / r_rel (KITTI devkit), ATE and
#    snippet ATE of the model and of the constant-velocity baseline, with the train / test / overall averages, into
#    results/odometry.{md,tex,json} and results/odometry_<seq>.png.
# Paper setting: DATA=kitti_odometry RES=1024x384 TRAINER=ddp_8xv100 (both stages on kitti_eigen).
data: synthetic_odometry
# null: the choice of `protocols.<data>` below; --stereo-data / --pose-data (STEREO_DATA= / POSE_DATA=) override.
stereo_data: null
pose_data: null
resolution: 256x96
trainer: cpu
schedule: auto
# Train both stages once per seed (seed=S) and report mean ± std; --seeds / SEEDS="0 1" replace it. []: once, with
# the experiments' own seed.
seeds: []
stereo_experiment: paper_sp
pose_experiment: paper_pose
runs_dir: runs/tables
# The published tables (written with --publish; make publishes the default setting only). Without --publish the
# tables go to <runs_dir>/odometry.*, beside the runs.
output: results/odometry
# Per evaluation data: the data of the stereo and pose stages, and `world_overrides`, overrides of the synthetic
# world that the pose stage and the evaluation both get (they must read the same world folder; data.world.*
# and data.world_root overrides in ARGS or pose.ARGS reach the evaluation too).
protocols:
  # The default: the synthetic world. Stereo on data=synthetic (the ablation's world), pose on data=synthetic_eigen
  # (the world with its long drives in the raw layout: the depth train drives plus long drives 10-12, as KITTI's
  # Eigen train split holds the drives of the paper's train sequences), scored on data=synthetic_odometry: train
  # 10-12, test 13 (the depth drives 00-09, ~37 m, are shorter than the devkit's segments and not scored). Each
  # long drive is 1550 frames (seed 0: 1.02-1.12 km), so every segment length of 100 ... 800 m is scored.
  synthetic_odometry:
    stereo_data: synthetic
    pose_data: synthetic_eigen
    world_overrides: []
  # The paper: both stages on the Eigen train split (which contains the drives of sequences 01 02 06 08 09 10),
  # scored on all of 00-10: train 01 02 06 08 09 10, test 00 03 04 05 07.
  kitti_odometry:
    stereo_data: kitti_eigen
    pose_data: kitti_eigen
  # SfMLearner's protocol (an alternative, not the paper's): the pose stage on odometry 00-08, test 09 10.
  kitti_odometry_sfmlearner:
    stereo_data: kitti_eigen
    pose_data: kitti_odometry_sfmlearner
evaluation:
  align: none
  segment_lengths: [100, 200, 300, 400, 500, 600, 700, 800]
  segment_step: 10
  # SfMLearner's snippet ATE over every window of 5 frames (conf/eval.yaml); null: not computed.
  snippet_length: 5
  # Overrides of the evaluation data (eval.data.KEY=VALUE), e.g. eval.data.root=/data/kitti_odometry/dataset
  # (default $KITTI_ODOMETRY); training ARGS never reach it except the synthetic world's.
  data: {}
