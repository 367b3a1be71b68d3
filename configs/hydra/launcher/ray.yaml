# @package hydra.launcher
# Ray: needs the optional extra (`pip install -e ".[ray]"`: hydra-ray-launcher, ray; it pins
# cloudpickle<3 and the project keeps joblib<1.6 for it). address null starts a local Ray
# instance; "auto" or "ray://host:10001" joins a running cluster.
_target_: hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher
ray:
  init:
    address: null
  remote:  # ray.remote options for each job
    num_cpus: 1
