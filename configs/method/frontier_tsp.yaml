# Baseline: open TSP tour over frontier viewpoints, replanned when its first viewpoint is
# explored (after FAEL, Huang et al. 2023). get_jax.search.baselines.FrontierTsp; keys =
# FrontierTspConfig fields; the tour solver takes the root config's tsp node.
defaults:
  - schema_frontier_tsp  # get_jax.schemas (keys, types, ranges, defaults)
  - _self_
frontier:
  split_m: 8.0  # one viewpoint per 8 m tile of a cluster (viewpoint sampling)
