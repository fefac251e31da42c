# What every trainer config shares (cpu, gpu and ddp_8xv100 start from it with `defaults: [default]` and set
# only what differs). On its own (`trainer=default`) Lightning picks the accelerator.
_target_: lightning.pytorch.Trainer
accelerator: auto
devices: 1
strategy: auto
precision: 32-true
# The experiments' own schedules replace these (conf/experiment/*.yaml); max_steps=-1: epochs decide.
max_epochs: 200
max_steps: -1
log_every_n_steps: 50
check_val_every_n_epoch: 1
val_check_interval: null
num_sanity_val_steps: 0
gradient_clip_val: null
deterministic: false
# cuDNN autotuning: on for GPUs (fixed input sizes), meaningless on CPU.
benchmark: false
# The DataModule's EpochSampler shards for DDP itself (resumable mid-epoch; see superdepth.data.sampling).
use_distributed_sampler: false
