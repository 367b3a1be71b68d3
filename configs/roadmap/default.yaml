# Sparse roadmap, explored raster and per-segment areas (get_jax/mapping/roadmap.py).
# Load with roadmap.config_to_spec_params(cfg.roadmap) -> (RoadmapSpec, RoadmapParams).
defaults:
  - schema  # get_jax.schemas: keys, types, ranges and the defaults
  - _self_
