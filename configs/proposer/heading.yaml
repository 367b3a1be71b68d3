# Proposer-quality ladder, language-free ablation: no model at all, the heading-first default
# order (D5, D4, D6, ...) re-ranked by the Evaluator alone; no model call, no model latency.
# get_jax/dout/ladder.py.
defaults:
  - schema_heading  # get_jax.schemas (keys, types, ranges, defaults)
  - _self_
kind: heading
name: heading
