# No experiment logging (the default): make_logger returns a logger whose methods do nothing.
defaults:
  - schema  # get_jax.schemas: keys, types, ranges and the defaults
  - _self_
