# Proposer-quality ladder, bottom rung: a uniformly random valid ranking per decision (seeded per
# world like the simulated proposer), re-ranked by the Evaluator. get_jax/dout/ladder.py.
kind: random
name: random
seed: 0
