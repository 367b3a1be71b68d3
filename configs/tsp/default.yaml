# Open asymmetric TSP tours (get_jax/planning/tsp.py); TSPConfig(**cfg).
defaults:
  - schema  # get_jax.schemas: keys, types, ranges and the defaults
  - _self_
