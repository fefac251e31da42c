# @package _global_
# The pose stage (paper section 3.3): PoseNet (SfMLearner without explainability) trained jointly with the
# stereo loss (Eq. 3) and the multi-view loss (Eq. 8, alpha_2 = 0.05) on triplets t-1, t, t+1, depth from
# the stereo model's disparity with the known focal length and baseline, so the translations are metric.
# Starts from a stereo checkpoint: init_from=runs/paper_sp/.../checkpoints/last.ckpt
# The paper gives no epoch count or learning rate for this stage: 40 epochs at 5e-4 are our choice.
defaults:
  - paper_sp

experiment_name: paper_pose
init_from: ???

model:
  stage: pose
  pose_net:
    _target_: superdepth.networks.posenet.PoseNet
    num_context: 2
    pose_scale: 0.01
  multiview_loss:
    _target_: superdepth.losses.objectives.MultiViewLoss
    alpha: 0.05
    reduction: mean

trainer:
  max_epochs: 40

data:
  context_offsets: [-1, 1]
