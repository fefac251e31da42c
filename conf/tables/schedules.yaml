# Training schedules of the table drivers (make ablation-table / resolution-sweep / odometry-table).
# `schedule: auto` (the drivers' default) takes `cpu` when trainer=cpu and `paper` otherwise.
#
# paper: nothing added: the experiment configs' own schedules (conf/experiment/paper_*.yaml: 200 epochs at
#   batch 8 for the stereo models, 10 epochs at batch 2 for the flip-augmentation fine-tune, ...).
# cpu: what fits this project's 2-core CPU machine on the synthetic world (266 training frames: 33 steps per
#   epoch at batch 8, 133 at the fine-tune's batch 2; the odometry table's 300-frame training drive: 37 per
#   epoch). 24 epochs are about the 800 steps of `make train`; every
#   schedule validates on its last epoch, so the best checkpoint (by val/abs_rel) can be the last one.
cpu:
  stereo: [trainer.max_epochs=24, trainer.max_steps=-1, trainer.check_val_every_n_epoch=4, data.num_workers=2]
  finetune: [trainer.max_epochs=2, trainer.max_steps=-1, trainer.check_val_every_n_epoch=1, data.num_workers=2]
  pose: [trainer.max_epochs=8, trainer.max_steps=-1, trainer.check_val_every_n_epoch=2, data.num_workers=2]
paper:
  stereo: []
  finetune: []
  pose: []
