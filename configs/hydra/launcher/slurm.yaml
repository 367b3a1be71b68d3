# @package hydra.launcher
# Slurm through submitit: one array job for the sweep, one task per Hydra job. Set partition
# (and account/qos where the cluster needs them) on the command line, e.g.
#   --multirun hydra/launcher=slurm hydra.launcher.partition=cpu run.seeds='[0],[1],[2]'
# The plugin's SlurmQueueConf (`submitit_slurm`) gives every key and its default; this file holds
# only the values that differ for a search episode sweep.
defaults:
  - submitit_slurm
  - _self_

timeout_min: 120  # per job; an episode sweep point is minutes on one CPU node
cpus_per_task: 4  # XLA's CPU thread pool; raise for big maps
mem_gb: 16  # a campus GET episode peaks near 6 GB
array_parallelism: 64  # array tasks running at once
