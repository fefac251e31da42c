# SLURM through hydra-submitit-launcher (`pip install -e '.[slurm]'`):
#   python -m superdepth.train -m hydra/launcher=slurm trainer=ddp_8xv100 upsampler=resize_conv,subpixel
# One job per multirun point, one node of 8 GPUs, one task per GPU (Lightning reads SLURM's environment).
# Requeue: submitit signals a job signal_delay_s before its time limit and requeues it (up to max_num_timeout
# times; a pre-empted job is requeued as well); the requeued job runs the same command line, and training
# resumes its run folder's last.ckpt because SLURM sets SLURM_RESTART_COUNT (docs/trust_and_durability.md).
# What a requeue loses is the work since the last checkpoint: set checkpoint_every_n_steps= accordingly.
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
signal_delay_s: 120
max_num_timeout: 3
