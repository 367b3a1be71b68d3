# Baseline: nearest frontier cluster by A* path length (after Yamauchi 1997).
# get_jax.search.baselines.FrontierNearest; keys = FrontierNearestConfig fields.
defaults:
  - schema_frontier_nearest  # get_jax.schemas (keys, types, ranges, defaults)
  - _self_
