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
#   the pose net alone, on the stereo model's depth; its disparity of each sample is computed once and cached,
#   model.frozen_disparity_cache_mb; flips without the stereo swap, which need no partner images of the context
#   frames; the decoded views kept in each loader worker, data.view_cache_mb, so that from the third epoch on
#   hardly anything is decoded again) for 10 epochs, the learning rate cut to 0.4x every 4 epochs, in float32,
#   validated on epochs 5 and 10.
#   Test drive 13 (docs/odometry.md): 14.7 % / 6.4 deg/100 m after 10 epochs on a fresh clone, 0.18-0.21 s per step
#   once cached, the whole make odometry-table in 58 min; 5 epochs at 0.58 s per step scored 21 % / 9 and 46 % / 24.
cpu:
  stereo: [trainer.max_epochs=24, trainer.max_steps=-1, trainer.check_val_every_n_epoch=4, data.num_workers=2]
  finetune: [trainer.max_epochs=2, trainer.max_steps=-1, trainer.check_val_every_n_epoch=1, data.num_workers=2]
  pose: [model.freeze_depth=true, data.augment.flip_mode=mirror, trainer.precision=32, trainer.max_epochs=10, trainer.max_steps=-1,
         trainer.check_val_every_n_epoch=5, model.scheduler.step_size=4, model.scheduler.gamma=0.4, data.num_workers=2,
         data.view_cache_mb=1024]
  # The resolution sweep: the same number of epochs at every resolution (12 on the 266 frames of
  # data=synthetic_hires: 396 steps at batch 8), validated every 2 epochs for the learning curves; the decoded,
  # resized views are kept in the loader workers (1280x384 PNGs cost more to decode than a small step).
  sweep: [trainer.max_epochs=12, trainer.max_steps=-1, trainer.check_val_every_n_epoch=2, data.num_workers=2,
          data.view_cache_mb=1024]
paper:
  stereo: []
  finetune: []
  pose: []
  sweep: []
