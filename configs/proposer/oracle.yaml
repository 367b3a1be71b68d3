# Proposer-quality ladder, UPPER BOUND with privileged information: ranks the segments by the
# geodesic progress toward the target each direction gives on the simulator's ground truth
# (get_jax/sim/oracle.py). Only in simulated episodes; never a default, never in a
# GET-vs-baselines table.
defaults:
  - schema_oracle  # get_jax.schemas (keys, types, ranges, defaults)
  - _self_
kind: oracle
name: oracle
