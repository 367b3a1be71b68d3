# Simulated LLM Proposer for offline experiments (get_jax/dout/simulated.py). Keys equal the
# fields of SimulatedProposerConfig. Deterministic given `seed`.
defaults:
  - schema_simulated  # get_jax.schemas (keys, types, ranges, defaults)
  - _self_
kind: simulated
# Commonsense relevance of visible classes per target (keys are the scenes' class names, case
# does not matter); "{instance_prefix}" is replaced by the task instance's prefix in lower case
# ("A-105" -> "a"); a key with "*" is a pattern for the classes no plain key names.
relevance:
  vehicle: {vehicle: 1.0, parking: 0.9, road: 0.5, building: 0.05}
  classroom:
    "sign_building_{instance_prefix}": 1.0   # the target's building sign
    door_sign: 0.8
    door: 0.7
    corridor: 0.6
    walkway: 0.2
    floor: 0.4                               # inside a building (floor, walls, pillars) ...
    wall: 0.3
    pillar: 0.2
    lawn: -0.2                               # ... not out among the lawns and trees
    tree: -0.2
    "sign_building_*": -0.3                  # another building's sign: the target is elsewhere
