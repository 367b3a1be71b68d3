# @package hydra.launcher
# Slurm through submitit: one array job for the sweep, one task per Hydra job. Set partition
# (and account/qos where the cluster needs them) on the command line, e.g.
#   --multirun hydra/launcher=submitit_slurm hydra.launcher.partition=cpu seed='range(20)'
# Keys are the plugin's SlurmQueueConf (validated against it).
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j  # job scripts, pickles and logs
timeout_min: 120  # per job; an episode sweep point is minutes on one CPU node
cpus_per_task: 4  # XLA's CPU thread pool; raise for big maps
gpus_per_node: null  # e.g. 1 with a CUDA jaxlib
tasks_per_node: 1
mem_gb: 16
nodes: 1
name: ${hydra.job.name}
stderr_to_stdout: false
partition: null
qos: null
comment: null
constraint: null
exclude: null
gres: null
cpus_per_gpu: null
gpus_per_task: null
mem_per_gpu: null
mem_per_cpu: null
account: null
signal_delay_s: 120  # USR1 this long before the time limit
max_num_timeout: 0  # no automatic resubmission (jobs do not checkpoint)
additional_parameters: {}  # extra sbatch options, e.g. {mail-type: END}
array_parallelism: 64  # array tasks running at once
setup: null  # shell lines run before srun, e.g. ["source .venv/bin/activate"]
