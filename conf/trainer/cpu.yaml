# Single-process CPU training. precision=auto: bf16 autocast on a CPU that computes bf16 in hardware (AMX-BF16 or
# AVX-512 BF16), where it is measured 2.6x faster than float32; float32 elsewhere, where bf16 is measured 2.7x
# slower (superdepth.precision, docs/training.md). The run's config and metrics.json record the precision chosen.
# The warps keep their sampling grids in fp32 regardless.
defaults:
  - default
  - _self_

accelerator: cpu
precision: auto
log_every_n_steps: 10
