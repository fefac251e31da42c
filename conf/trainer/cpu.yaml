# Single-process CPU training. bf16 autocast is on because it is measured faster on CPU here
# (docs/benchmarks.md); the warps keep their sampling grids in fp32 regardless.
defaults:
  - default
  - _self_

accelerator: cpu
precision: bf16-mixed
log_every_n_steps: 10
