# Training schedules of the table drivers (make ablation-table / resolution-sweep / odometry-table).
# `schedule: auto` (the drivers' default) takes `cpu` when trainer=cpu and `paper` otherwise.
#
# paper: nothing added: the experiment configs' own schedules (conf/experiment/paper_*.yaml: 200 epochs at
#   batch 8 for the stereo models, 10 epochs at batch 2 for the flip-augmentation fine-tune, ...).
# cpu: what fits this project's 2-core CPU machine on the synthetic world (266 training frames: 33 steps per
#   epoch at batch 8, 133 at the fine-tune's batch 2). 24 epochs are about the 800 steps of `make train`; every
#   schedule validates on its last epoch, so the best checkpoint (by val/abs_rel) can be the last one.
#   The pose stage (odometry table) trains on data=synthetic_eigen's 4910 triplets (the depth train drives and
#   the three long train drives: 613 steps per epoch at batch 8) with the depth net frozen (model.freeze_depth:
#   the pose net alone, on the stereo model's depth, cheaper per step than the paper's joint optimisation; flips
#   without the stereo swap, which need no partner images of the context frames)
#   for 5 epochs, the learning rate cut to 0.4x every 2 epochs, in float32. On the test drive, one run per
#   setting except float32: float32 21 % / 9 deg/100 m and 46 % / 24 (two runs: the spread is that large);
#   bf16-mixed with the frozen depth net in bfloat16 (the pose net and its loss run in float32 whatever the
#   trainer's precision) 33 % / 17, at about the same step time; all bf16-mixed 40 % / 21 (docs/odometry.md).
cpu:
  stereo: [trainer.max_epochs=24, trainer.max_steps=-1, trainer.check_val_every_n_epoch=4, data.num_workers=2]
  finetune: [trainer.max_epochs=2, trainer.max_steps=-1, trainer.check_val_every_n_epoch=1, data.num_workers=2]
  pose: [model.freeze_depth=true, data.augment.flip_mode=mirror, trainer.precision=32, trainer.max_epochs=5, trainer.max_steps=-1,
         trainer.check_val_every_n_epoch=1, model.scheduler.step_size=2, model.scheduler.gamma=0.4, data.num_workers=2]
paper:
  stereo: []
  finetune: []
  pose: []
