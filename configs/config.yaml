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

planner:
  local_target:
    params:
      # d* = v_max * latency: with the commitment rule (method.additions.commit_distance_m) the robot
      # decides again only near its local target, so the target sits at the planner's 8 m cap
      decision_latency_s: 8.0

run:
  seeds: [0]  # one world + task per seed
  episodes: 1  # episodes per seed (same world, task and start: repeated search)
  keep_map: true  # repeated episodes start from the previous episode's octomap
  change_task: false  # true: episodes after the first draw a new start and target (same world)
  task: null  # instance name (e.g. vehicle-3); null: drawn from the scene prior with the seed
  start: null  # [x, y, yaw]; null: a random free start drawn with the seed
  time_budget_s: null  # null: the scene's time_budget_s
  png: true  # top-down picture per episode
  record_sequence: true  # the decisions' inputs as a dout.sequence .npz per episode
  task_map_path: null  # null: <output_dir>/task_maps.json (memory.path is for the main job)
  progress_every: 10  # progress line every this many decisions
  # every DoUT decision's record gets the oracle's ranking at its pose (get_jax.sim.oracle, the
  # simulator's ground truth) and the Kendall tau of D and D* to it: the proposer ladder's
  # diagnostic, never an input to a decision
  oracle_tau: true
