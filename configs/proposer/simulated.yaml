# Simulated LLM Proposer for offline experiments (get_jax/dout/simulated.py). Keys equal the
# fields of SimulatedProposerConfig. Deterministic given `seed`.
kind: simulated
name: simulated
seed: 0
learning: true           # in-context learning from the Evaluator's feedback (D*, C*)
learning_rate: 1.0       # normalised step per consumed feedback
w0: [-1.0, 0.0, -0.3]    # initial weights of (relevance, perceived nearness, turn)
score_noise: 0.1         # score noise, standardised units
distance_noise: 0.5      # log-normal sigma of the perceived obstacle distance (poor distance sense)
format_error_rate: 0.5   # initial probability of a mandatory-criteria violation per reply
format_learning: 0.5     # error-rate factor per mandatory feedback received (learning on)
error_kinds: [no_braces, commas, drop_item, duplicate, out_of_range]
chars_per_token: 4.0
prompt: dout_v1
presence_fraction: 0.002  # pixel fraction of a segment at which a class is 63 % "seen"
relevance_floor: 0.1      # relevance spread below this gives no preference
cue_bonus: 5.0            # extra (standardised) relevance where the instance's own cue shows
cue_presence_fraction: 0.0002  # cues ("Building A" sign) are noticed at a few far-off pixels
# text (building signs) is read only where it spans legible_rows_px rows of the 768-row image a
# VLM is sent: the 8 m x 1.8 m roof sign to about 55 m, the corridor-end sign to about 45 m
text_classes: ["sign_building_*"]
legible_rows_px: 8.0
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
