# `make odometry-table` (experiments/odometry_table.py): the paper's Table 2. The sub-pixel stereo model
# (reused from the ablation table when it exists), then the pose stage (experiment=paper_pose) fine-tuned from
# it on odometry sequences, then task=odometry: per sequence t_rel / r_rel (KITTI devkit) and ATE, with the
# train / test / overall averages, into results/odometry.{md,tex,json} and results/odometry_<seq>.png.
# Paper setting: DATA=kitti_odometry STEREO_DATA=kitti_eigen RES=1024x384 TRAINER=ddp_8xv100.
data: synthetic_odometry
stereo_data: synthetic
resolution: 256x96
trainer: cpu
schedule: auto
stereo_experiment: paper_sp
pose_experiment: paper_pose
runs_dir: runs/tables
output: results/odometry
# Extra overrides of the pose-stage run for the default data only. 300 frames per long drive (263 / 243 m for
# seed 0) give the 100 m and 200 m segments of the devkit metric and render in a few minutes; the full
# 100 ... 800 m set needs the config's own 1200.
data_overrides:
  synthetic_odometry: [data.world.odometry_frames=300]
evaluation:
  align: none
  segment_lengths: [100, 200, 300, 400, 500, 600, 700, 800]
  segment_step: 10
