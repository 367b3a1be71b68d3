# @package _global_
# The proposer-quality ladder: GET with each rung as its Proposer, both scenes, 30 seeds paired
# by seed: random (a uniformly random valid ranking), heading (no model: the Evaluator alone),
# simulated (the default simulated VLM), oracle (UPPER BOUND with the simulator's ground truth;
# never a default, never in a GET-vs-baselines table). configs/proposer/<rung>.yaml.
#   python -m experiments.search -m +experiment=proposer_ladder
# Small version: ... -m +experiment=proposer_ladder run.seeds=[0] scene=campus
# Writes outputs/experiments/proposer_ladder/<date_time>/<job>/ (one job per rung x scene): the
# files of first_search; every DoUT decision's record holds its Kendall tau to the oracle.
defaults:
  - override /method: get

hydra:
  sweeper:
    params:
      proposer: random,heading,simulated,oracle
      scene: campus,buildings
  sweep:
    dir: outputs/experiments/proposer_ladder/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  run:
    dir: outputs/experiments/proposer_ladder/${now:%Y-%m-%d_%H-%M-%S}

run:
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23,
          24, 25, 26, 27, 28, 29]
  episodes: 1
  change_task: false
