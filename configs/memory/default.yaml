# Task probability map (get_jax/memory/gmm.py, store.py). Keys equal the field names:
# GMMSpec(**spec), GMMParams(**params).
spec:
  capacity: 32  # M, components per class layer
  dim: 3  # k, positions are 3-D world coordinates (m)
  overflow: merge_closest  # merge_closest | evict_weakest, when all M slots are used (counted)
  merge_rule: nearest  # nearest | heaviest, which candidate a new component merges into
params:
  sigma_sq_per_size_m: 0.25  # σ² = 0.25 m · object size (m), paper "σ² proportional to size"
  cov_floor_m2: 1.0e-4  # covariance eigenvalues stay ≥ this (finite density)
  fade_rate: 0.3  # a searched-and-empty component keeps 70 % of its weight
  prune_weight: 0.01  # faded components below this normalised weight are dropped
path: outputs/memory/task_maps.json  # relative to the working directory; saved after every success
