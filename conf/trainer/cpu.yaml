# Single-process CPU training. bf16 autocast is on because it is measured faster on CPU here
# (docs/benchmarks.md); the warps keep their sampling grids in fp32 regardless.
_target_: lightning.pytorch.Trainer
accelerator: cpu
devices: 1
strategy: auto
precision: bf16-mixed
max_epochs: 200
max_steps: -1
log_every_n_steps: 10
check_val_every_n_epoch: 1
val_check_interval: null
num_sanity_val_steps: 0
gradient_clip_val: null
deterministic: false
benchmark: false
# The DataModule's EpochSampler shards for DDP itself (resumable mid-epoch; see superdepth.data.sampling).
use_distributed_sampler: false
