# Weights & Biases online: needs WANDB_API_KEY in the environment (start-up fails without it).
defaults:
  - schema  # get_jax.schemas: keys, types, ranges and the defaults
  - _self_
kind: wandb
