# Motion planning (get_jax/planning/): local target rules, A*, B-spline trajectory refinement.
# Nodes map to Spec/Params fields: LocalTargetPlanner.from_config(cfg.planner.local_target), ...
astar:
  inflate_radius_m: 0.4  # obstacle inflation by the robot radius (cell centre to cell centre)
  unknown_is_obstacle: false  # plan through unknown cells (the map is built while moving)
  shortcut: true  # take the direct line when its supercover is free (paper: "direct path")
  corner_rule: strict  # a diagonal step needs both side cells free
local_target:
  spec:
    n_angular: 9  # rays per direction over [-tol, +tol]
    n_radial: 64  # ranges per ray (range step d*/64 = 0.09 m at d* = 6 m)
    require_line_of_sight: true  # the ray to the target crosses no occupied cell
  params:
    robot_radius_m: 0.4  # clearance the target cell needs (reachability rule)
    v_max_mps: 1.0  # cruise speed
    decision_latency_s: 6.0  # expected reasoning-cycle time: d* = v_max * latency = 6 m
    # a direction whose farthest reachable point is nearer than this is blocked (D* goes on to
    # the next): facing a corridor wall 1.5 m away is not a move (the robot turned on the spot)
    min_distance_m: 3.0
    max_distance_m: 8.0
    angle_tolerance_rad: 0.2856  # pi/11: half of one of the 11 segments
    angle_weight: 1.0  # weight of the angular offset against the range shortfall
trajectory:
  knot_spacing_m: 0.3  # control-point spacing along the path (horizon (n_control - 3) * 0.3 m)
  v_nominal_mps: 0.8  # speed of the initial fit: dt = knot_spacing_m / v_nominal_mps
  spec:
    n_control: 30
    n_samples: 4  # cost samples per segment
    n_check: 10  # validation samples per segment
    n_iterations: 40  # fixed L-BFGS iterations (no gradient-norm stop)
    memory_size: 10
    linesearch_steps: 6  # most line-search evaluations per iteration
  params:
    w_smooth: 1.0
    w_collision: 200.0
    w_feasible: 50.0
    w_endpoint: 20.0
    safety_distance_m: 1.0
    safety_margin_m: 0.1  # hinge acts below d_safe + margin (without: curves ended just inside d_safe)
    collision_distance_m: 0.4  # robot radius
    v_max_mps: 1.0
    a_max_mps2: 1.0
    yaw_rate_max_radps: 1.0
    v_eps_mps: 0.1  # yaw rate is regularised / not checked below this speed
    max_time_scale: 4.0
