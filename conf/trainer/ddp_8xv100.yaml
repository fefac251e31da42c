# The paper's setting: 8 V100s in one node, DistributedDataParallel, one process per GPU.
# V100 has no bf16, hence fp16 autocast with loss scaling (16-mixed). `data.batch_size` is per GPU:
# the effective batch is 8 x data.batch_size.
defaults:
  - default
  - _self_

accelerator: gpu
devices: 8
num_nodes: 1
strategy: ddp
sync_batchnorm: false
precision: 16-mixed
benchmark: true
