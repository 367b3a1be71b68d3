# Weights & Biases online: needs WANDB_API_KEY in the environment (start-up fails without it).
kind: wandb
project: get_jax
entity: null  # wandb user or team; null = the account's default
group: null  # null = the sweep folder's name in a multirun, none in a single run
name: null  # null = "<job name>-<job number>" in a multirun, the run folder's name otherwise
tags: []
notes: null
