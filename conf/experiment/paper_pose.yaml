# @package _global_
# The pose stage (paper section 3.3): PoseNet (SfMLearner without explainability) trained jointly with the
# stereo loss (Eq. 3) and the multi-view loss (Eq. 8, alpha_2 = 0.05) on triplets t-1, t, t+1, depth from
# the stereo model's disparity with the known focal length and baseline, so the translations are metric.
# Starts from a stereo checkpoint: init_from=runs/paper_sp/.../checkpoints/last.ckpt
# Data: as in the paper, the triplets of the KITTI Eigen train split (data=kitti_eigen, which holds the drives
# of odometry sequences 01, 02, 06, 08, 09, 10); on the synthetic world its counterpart is data=synthetic_eigen.
# A data= on the command line replaces it (e.g. data=kitti_odometry_sfmlearner, the odometry layout's split).
# model.freeze_depth=true trains the pose net alone on the frozen depth (fast iteration, not the paper's).
# The paper gives no epoch count or learning rate for this stage: 40 epochs at 5e-4 are our choice.
defaults:
  - paper_sp
  - override /data: kitti_eigen

experiment_name: paper_pose
init_from: ???

model:
  stage: pose
  pose_net:
    _target_: superdepth.networks.posenet.PoseNet
    num_context: 2
    # Metric translations (about 1 m per frame) taken as they come out; only the rotation, a few hundredths
    # of a radian per frame, is scaled down (SfMLearner scales both by 0.01). See docs/odometry.md.
    translation_scale: 1.0
    rotation_scale: 0.01
    head_init_std: 1.0e-3
  multiview_loss:
    _target_: superdepth.losses.objectives.MultiViewLoss
    alpha: 0.05
    reduction: mean

trainer:
  max_epochs: 40

data:
  context_offsets: [-1, 1]
