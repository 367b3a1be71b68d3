# @package hydra.launcher
# Default multirun launcher: one process per job on the local cores (joblib's loky backend).
# `python -m experiments.<x> --multirun ...` runs up to n_jobs jobs at a time.
_target_: hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher
n_jobs: -1  # concurrent jobs; -1 = every local core (joblib convention), or set a number
backend: null  # null = loky (processes); "threading" would share one GIL and one JAX runtime
prefer: processes
require: null
verbose: 0
timeout: null  # seconds per job; null = no limit
pre_dispatch: 2*n_jobs
batch_size: auto
temp_folder: null
max_nbytes: null
mmap_mode: r
