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
# Commonsense relevance of visible classes per target; "{instance_prefix}" is replaced by the
# task instance's prefix in lower case ("A-105" -> "a").
relevance:
  vehicle: {vehicle: 1.0, parking: 0.9, road: 0.5, building: 0.05}
  classroom:
    "building_sign_{instance_prefix}": 1.0
    door_sign: 0.8
    door: 0.7
    corridor: 0.6
    building_sign: 0.2
    building: 0.2
