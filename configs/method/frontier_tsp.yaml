# Baseline: open TSP tour over frontier viewpoints, replanned when its first viewpoint is
# explored (after FAEL, Huang et al. 2023). get_jax.search.baselines.FrontierTsp; keys =
# FrontierTspConfig fields; the tour solver takes the root config's tsp node.
name: frontier_tsp
frontier:
  min_unknown_cells: 50
  min_cluster_cells: 5
  border_m: 1.0
  gain_radius_m: 6.0
  split_m: 8.0  # one viewpoint per 8 m tile of a cluster (viewpoint sampling)
max_viewpoints: 16  # the nearest viewpoints (straight line) in one tour
replan_s: 0.0  # > 0: also replan this often, s (0: only when the first viewpoint is done;
  # a 20 s period made the tour flip between the ends of a corridor in the buildings scene)
reach_radius_m: 1.5
keep_radius_m: 2.0
blacklist_radius_m: 3.0
max_goal_s: 60.0
max_path_queries: 8
retry_s: 30.0
update_task_map: false  # baselines keep no task map (the runner skips recording successes)
