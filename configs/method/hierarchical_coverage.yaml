# Baseline: local detailed viewpoint tour joined to a global coarse tour over exploring
# subspaces (after TARE, Cao et al. 2021). get_jax.search.baselines.HierarchicalCoverage; keys =
# HierarchicalCoverageConfig fields; the tour solver takes the root config's tsp node.
defaults:
  - schema_hierarchical_coverage  # get_jax.schemas (keys, types, ranges, defaults)
  - _self_
frontier:
  split_m: 4.0  # local viewpoints every 4 m of frontier
