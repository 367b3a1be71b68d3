# Proposer-quality ladder, bottom rung: a uniformly random valid ranking per decision (seeded per
# world like the simulated proposer), re-ranked by the Evaluator. get_jax/dout/ladder.py.
defaults:
  - schema_random  # get_jax.schemas (keys, types, ranges, defaults)
  - _self_
kind: random
name: random
