# The paper's setting: 8 V100s in one node, DistributedDataParallel, one process per GPU.
# V100 has no bf16, hence fp16 autocast with loss scaling (16-mixed). `data.batch_size` is per GPU:
# the effective batch is 8 x data.batch_size.
_target_: lightning.pytorch.Trainer
accelerator: gpu
devices: 8
num_nodes: 1
strategy: ddp
sync_batchnorm: false
precision: 16-mixed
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
