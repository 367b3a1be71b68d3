# @package _global_
# Ablation of the Evaluator's weights (Eq. merge_criteria, configs/evaluator/paper.yaml) on
# first-time search with GET: a 2^4 factorial over lambda1..lambda4, each weight at its paper
# value or switched off (0), i.e. the paper's weights, each term off alone, every pair, ...,
# all off (16 points) x both scenes, 3 seeds (small seed set; raise run.seeds for a full one).
#   python -m experiments.search -m +experiment=ablation_weights
# Small version: ... -m +experiment=ablation_weights run.seeds=[0] scene=campus
# Writes outputs/experiments/ablation_weights/<date_time>/<job>/ (one job per weight vector x
# scene): the files of first_search; the job's weights are in .hydra/overrides.yaml
# (evaluator.w_order=..., ...) and .hydra/config.yaml. The report turns success and path length
# into the ablation heat map. Re-scoring recorded decisions under 10^4 weight vectors without
# new episodes: python -m experiments.rescore <run dirs> --out <dir> (docs/experiments.md).
defaults:
  - override /method: get

hydra:
  sweeper:
    params:
      evaluator.w_order: 2.5,0.0    # lambda1, Order(i)
      evaluator.w_safety: 10.0,0.0  # lambda2, C_s
      evaluator.w_revisit: 3.0,0.0  # lambda3, C_r
      evaluator.w_turn: 1.5,0.0     # lambda4, C_d
      scene: campus,buildings
  sweep:
    dir: outputs/experiments/ablation_weights/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  run:
    dir: outputs/experiments/ablation_weights/${now:%Y-%m-%d_%H-%M-%S}

run:
  seeds: [0, 1, 2]
  episodes: 1
  change_task: false
