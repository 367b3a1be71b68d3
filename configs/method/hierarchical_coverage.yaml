# Baseline: local detailed viewpoint tour joined to a global coarse tour over exploring
# subspaces (after TARE, Cao et al. 2021). get_jax.search.baselines.HierarchicalCoverage; keys =
# HierarchicalCoverageConfig fields; the tour solver takes the root config's tsp node.
name: hierarchical_coverage
frontier:
  min_unknown_cells: 50
  min_cluster_cells: 5
  border_m: 1.0
  gain_radius_m: 6.0
  split_m: 4.0  # local viewpoints every 4 m of frontier
local_window_m: 30.0  # side of the local planning window (detailed tour, exact A*)
local_max_viewpoints: 10  # viewpoints of the local tour (Held-Karp exact up to tsp.exact_max_n)
subspace_m: 16.0  # side of a global subspace (exploring / explored / unknown)
global_max_subspaces: 24  # exploring subspaces in the global tour (distances on the roadmap)
replan_s: 0.0  # > 0: also replan this often, s (0: only when the goal is explored/reached)
reach_radius_m: 1.5
keep_radius_m: 2.0
blacklist_radius_m: 3.0
max_goal_s: 60.0
max_path_queries: 8
retry_s: 30.0
update_task_map: false  # baselines keep no task map (the runner skips recording successes)
