# Motion planning (get_jax/planning/): local target rules, A*, B-spline trajectory refinement.
# Nodes map to Spec/Params fields: LocalTargetPlanner.from_config(cfg.planner.local_target), ...
defaults:
  - schema  # get_jax.schemas: keys, types, ranges and the defaults
  - _self_
local_target:
  params:
    # a direction whose farthest reachable point is nearer than this is blocked (D* goes on to
    # the next): facing a corridor wall 1.5 m away is not a move (the robot turned on the spot)
    min_distance_m: 3.0
