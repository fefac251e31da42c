# One CUDA GPU with bf16 autocast (Ampere or newer). On V100 and older use trainer.precision=16-mixed.
defaults:
  - default
  - _self_

accelerator: gpu
precision: bf16-mixed
benchmark: true
