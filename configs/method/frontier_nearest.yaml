# Baseline: nearest frontier cluster by A* path length (after Yamauchi 1997).
# get_jax.search.baselines.FrontierNearest; keys = FrontierNearestConfig fields.
name: frontier_nearest
frontier:  # get_jax.search.baselines.frontiers.FrontierConfig
  min_unknown_cells: 50  # unknown components smaller than this are ray gaps, not space
  min_cluster_cells: 5  # smaller frontier clusters are dropped
  border_m: 1.0  # unknown cells within this of the world edge (or beyond) are ignored
  gain_radius_m: 6.0  # information gain window (half-side), m
  split_m: 0.0  # 0: one viewpoint per connected cluster (classic)
reach_radius_m: 1.5  # a goal this close is reached
keep_radius_m: 2.0  # the goal stays while frontier cells are this close to it
blacklist_radius_m: 3.0  # viewpoints near a reached-but-uncleared / unreachable goal are skipped
max_goal_s: 60.0  # a goal held this long is given up
max_path_queries: 8  # A* queries per decision (best straight-line bound first; exact)
retry_s: 30.0  # with nothing left, clear the blacklist at most this often
update_task_map: false  # baselines keep no task map (the runner skips recording successes)
