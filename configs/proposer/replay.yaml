# Replay a recorded cassette (JSONL keyed by the prompt hash) exactly, offline. `mode: record`
# wraps `inner` (another proposer profile, composed by the caller) and appends to the cassette.
defaults:
  - schema_replay  # get_jax.schemas (keys, types, ranges, defaults)
  - _self_
