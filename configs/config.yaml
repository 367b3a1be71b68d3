# Root config of the main job (experiments/search.py, `make demo`, get_jax.sim.runner):
# one reasoning-search episode of GET in the campus scene with the simulated proposer and the
# paper's weights.
# Examples: scene=small, method=get, proposer=gpt-4o, run.seeds=[0,1,2], run.episodes=3.
defaults:
  - main_schema  # get_jax.schemas: the typed, checked schema of every group
  - scene: campus
  - sensor@sensor.lidar: lidar
  - sensor@sensor.camera: camera
  - sensor@sensor.detector: detector
  - sensor@sensor.robot: robot
  - sensor@sensor.latency: latency
  - method: get
  - proposer: simulated
  - evaluator: paper
  - octomap: campus
  - esdf: default
  - roadmap: default
  - perception: default
  - planner: default
  - memory: default
  - tsp: default
  - search: default
  - logger: none
  - override hydra/launcher: joblib
  - _self_

# Shared physical constants, each defined once and referenced here (the simulator's robot and
# sensors, configs/sensor/, are the robot the planner and perception plan for):
# - v_max: sensor.robot.max_speed_mps; the number of segments N: evaluator.num_segments;
# - the LiDAR mount: sensor.lidar.lidar_xyz_m (the camera sits perception.camera
#   .lidar_camera_xyz_m above it: sensor.camera.camera_xyz_m 0.6 = 0.45 + 0.15);
# - the planning radius: planner.trajectory.params.collision_distance_m (0.4 m: the body,
#   sensor.robot.radius_m 0.35, plus a tracking margin); the A* inflation
#   search.motion.inflate_radius_m 0.6 adds a grid cell on top.
sensor:
  camera:
    n_segments: ${evaluator.num_segments}
perception:
  spec:
    n_segments: ${evaluator.num_segments}
  camera:
    lidar_xyz_m: ${sensor.lidar.lidar_xyz_m}
planner:
  local_target:
    params:
      robot_radius_m: ${planner.trajectory.params.collision_distance_m}
      v_max_mps: ${sensor.robot.max_speed_mps}
      # d* = v_max * latency, capped at the planner's 8 m (max_distance_m): the local target
      # sits at the cap
      decision_latency_s: 8.0
  trajectory:
    params:
      v_max_mps: ${sensor.robot.max_speed_mps}

# run: what the main job runs (seeds, episodes, repeated search, task, start, pictures, records,
# the oracle's tau): get_jax.schemas.RunConfig holds every key with its default and meaning.
