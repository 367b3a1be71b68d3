# @package _global_
# GET's additions beyond the paper (configs/method/get.yaml, `additions`), each toggled in turn
# against GET as configured (ablate=none), paired by seed, both scenes, 30 seeds: an addition
# stays only if it shortens the mean path with a paired 95 % bootstrap interval that excludes 0
# on at least one scene, or it fixes a documented failure a test reproduces.
#   python -m experiments.search -m +experiment=ablation_additions
# Small version: ... -m +experiment=ablation_additions run.seeds=[0] scene=campus
# Writes outputs/experiments/ablation_additions/<date_time>/<job>/ (one job per toggle x scene):
# the files of first_search; the toggle is the job's `+ablate=<name>` override.
defaults:
  - override /method: get

hydra:
  sweeper:
    params:
      +ablate: none,mark_checked,recovery_loop
      scene: campus,buildings
  sweep:
    dir: outputs/experiments/ablation_additions/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  run:
    dir: outputs/experiments/ablation_additions/${now:%Y-%m-%d_%H-%M-%S}

run:
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23,
          24, 25, 26, 27, 28, 29]
  episodes: 1
  change_task: false
