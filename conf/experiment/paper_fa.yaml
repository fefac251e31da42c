# @package _global_
# "Ours-FA": fine-tune the baseline with the differentiable flip-augmentation layer. The paper: lr 5e-5,
# batch 2, loss on the first 2 pyramid scales only. It gives no epoch count; 10 epochs is our choice.
# Needs the stereo checkpoint to start from: init_from=runs/paper_baseline/.../checkpoints/last.ckpt
defaults:
  - paper_baseline

experiment_name: paper_fa
init_from: ???

model:
  flip_augmentation: true
  stereo_loss:
    num_scales: 2
  optimizer:
    lr: 5.0e-5

trainer:
  max_epochs: 10

data:
  batch_size: 2
