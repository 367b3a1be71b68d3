# Weights & Biases without network: each Hydra job writes its run under <run_dir>/wandb/
# (offline-run-*/, with the resolved config in files/config.yaml). Upload later with
# `wandb sync <run_dir>/wandb/offline-run-*`.
kind: wandb_offline
project: get_jax
entity: null  # wandb user or team; null = the account's default
group: null  # null = the sweep folder's name in a multirun, none in a single run
name: null  # null = "<job name>-<job number>" in a multirun, the run folder's name otherwise
tags: []
notes: null
