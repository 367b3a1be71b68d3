# ESDF window around the robot (get_jax/mapping/esdf.py).
# Load with esdf.config_to_spec_params(cfg.esdf) -> (EsdfSpec, EsdfParams).
defaults:
  - schema  # get_jax.schemas: keys, types, ranges and the defaults
  - _self_
