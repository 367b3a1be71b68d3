# Baseline: frontier utility U = G (1 + semantic_weight S) / (L + cost_offset_m), S = area of
# target-related labels of the semantic octomap near the viewpoint (after Sem, Papatheodorou et
# al. 2023). get_jax.search.baselines.SemanticFrontier; keys = SemanticFrontierConfig fields.
name: semantic_frontier
frontier:
  min_unknown_cells: 50
  min_cluster_cells: 5
  border_m: 1.0
  gain_radius_m: 6.0  # G: unknown cells within this (square half-side) of the viewpoint
  split_m: 6.0
semantic_weight: 4.0
semantic_radius_m: 8.0  # S counts related labels within this square half-side, m
semantic_area_m2: 10.0  # S = related area / this
cost_offset_m: 2.0
semantic_band_m: [0.0, 3.0]  # label map from the highest occupied voxel in this band (world z);
  # null: the whole height (in the buildings scene, roofs then hide doors and corridors)
related_classes:  # target class -> classes of the label map that count as related
  vehicle: [vehicle, parking]
  door: [door, door_sign, corridor]
reach_radius_m: 1.5
keep_radius_m: 2.0
blacklist_radius_m: 3.0
max_goal_s: 60.0
max_path_queries: 12
retry_s: 30.0
update_task_map: false  # baselines keep no task map (the runner skips recording successes)
