# Every simulator sensor and base model at once (what `+sensor=sim` composes):
# sensor.lidar, sensor.camera, sensor.detector, sensor.latency, sensor.robot.
# Load with get_jax.sim.episode.episode_from_config(cfg.scene, cfg.sensor).
defaults:
  - lidar@lidar
  - camera@camera
  - detector@detector
  - latency@latency
  - robot@robot
  - _self_
