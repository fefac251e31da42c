# One CUDA GPU with bf16 autocast (Ampere or newer). On V100 and older use trainer.precision=16-mixed.
_target_: lightning.pytorch.Trainer
accelerator: gpu
devices: 1
strategy: auto
precision: bf16-mixed
max_epochs: 200
max_steps: -1
log_every_n_steps: 50
check_val_every_n_epoch: 1
val_check_interval: null
num_sanity_val_steps: 0
gradient_clip_val: null
deterministic: false
benchmark: true
# The DataModule's EpochSampler shards for DDP itself (resumable mid-epoch; see superdepth.data.sampling).
use_distributed_sampler: false
