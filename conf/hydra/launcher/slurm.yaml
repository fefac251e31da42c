# SLURM through hydra-submitit-launcher (`pip install -e '.[slurm]'`):
#   python -m superdepth.train -m hydra/launcher=slurm trainer=ddp_8xv100 upsampler=resize_conv,subpixel
# One job per multirun point, one node of 8 GPUs, one task per GPU (Lightning reads SLURM's environment).
defaults:
  - submitit_slurm

timeout_min: 4320
nodes: 1
tasks_per_node: 8
gpus_per_node: 8
cpus_per_task: 8
mem_gb: 256
partition: null
name: ${hydra.job.name}
