# @package hydra.launcher
# submitit's local executor: each job is a separate `python -m submitit...` process on this
# machine, with the same folder layout and pickled job as on Slurm. Use it to check a Slurm sweep
# before submitting it. Keys are the plugin's LocalQueueConf (validated against it).
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j  # job scripts, pickles and logs
timeout_min: 60  # per job
cpus_per_task: null
gpus_per_node: null
tasks_per_node: 1
mem_gb: null
nodes: 1
name: ${hydra.job.name}
stderr_to_stdout: false
