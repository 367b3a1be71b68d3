# @package _global_
# Proposer learning curves (paper Fig. 6 shape): cosine similarity and Kendall's tau between D
# and D* over the decisions, in-context learning on vs off, for several simulated-proposer
# profiles standing in for the paper's LLMs: score noise (how well the model reads the
# panorama) 0.05 / 0.1 / 0.3 x learning rate (how fast it absorbs the Evaluator's feedback)
# 0.3 / 1.0 (configs/proposer/simulated.yaml), 6 profiles over 30 tasks x 5 decisions.
# Primary config: configs/dout_learning.yaml (experiments/dout_learning.py).
#   python -m experiments.dout_learning -m +experiment=proposer_learning
# Small version: ... -m +experiment=proposer_learning sequence.num_tasks=3
#   sequence.decisions_per_task=2 proposer.learning_rate=1.0  (the command line replaces a sweep)
# A real model's replies recorded to a cassette replay offline (no sweep):
#   python -m experiments.dout_learning proposer=replay proposer.cassette=<cassette.jsonl>
# Writes outputs/experiments/proposer_learning/<date_time>/<job>/ (one job per profile):
#   learning_curve.csv/.png, probe_propositions.csv, records_learning_{on,off}.jsonl,
#   records_dot.jsonl, calls_per_task.csv/.png, summary.json, sequence.npz,
#   .hydra/{config,overrides}.yaml (the profile: proposer.score_noise=..., learning_rate=...).
defaults:
  - override /hydra/launcher: joblib  # the primary config's default is the sequential one

hydra:
  sweeper:
    params:
      proposer.score_noise: 0.05,0.1,0.3
      proposer.learning_rate: 0.3,1.0
  sweep:
    dir: outputs/experiments/proposer_learning/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  run:
    dir: outputs/experiments/proposer_learning/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false

out_dir: ${hydra:runtime.output_dir}  # each job writes into its own Hydra folder
variants: [learning_on, learning_off]
sequence:
  num_tasks: 30
  decisions_per_task: 5
