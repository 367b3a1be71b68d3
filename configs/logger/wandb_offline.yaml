# Weights & Biases without network: each Hydra job writes its run under <run_dir>/wandb/
# (offline-run-*/, with the resolved config in files/config.yaml). Upload later with
# `wandb sync <run_dir>/wandb/offline-run-*`.
defaults:
  - schema  # get_jax.schemas: keys, types, ranges and the defaults
  - _self_
kind: wandb_offline
