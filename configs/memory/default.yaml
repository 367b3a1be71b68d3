# Task probability map (get_jax/memory/gmm.py, store.py). Keys equal the field names:
# GMMSpec(**spec), GMMParams(**params).
defaults:
  - schema  # get_jax.schemas: keys, types, ranges and the defaults
  - _self_
path: outputs/memory/task_maps.json  # relative to the working directory; saved after every success
