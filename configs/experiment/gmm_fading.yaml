# @package _global_
# Task maps with and without fading: GET, repeated search with run.change_task=true (every
# episode after the first draws a new start and target), 5 episodes per seed, 5 seeds, both
# scenes, memory.params.fade_rate 0.0 (no fading: a searched-and-empty component keeps its
# weight) vs 0.3 (configs/memory/default.yaml). The report compares path length and time over
# the episodes k>=1. Fading acts only on the layer of the episode's own target (the task map
# keeps one GMM layer per target), so only an episode whose target an earlier episode of its
# seed looked for can differ; the report counts them. The simulator has no target that moves
# between tasks, and a changed task is a new target, so this experiment can show fading only
# where a drawn target recurs.
#   python -m experiments.search -m +experiment=gmm_fading
# Small version: ... -m +experiment=gmm_fading run.seeds=[0] run.episodes=2
# Writes outputs/experiments/gmm_fading/<date_time>/<job>/ (one job per fade_rate x scene): the
# files of repeated_search_changed (task_maps_seed<seed>.json holds the faded task maps).
defaults:
  - override /method: get

hydra:
  sweeper:
    params:
      memory.params.fade_rate: 0.0,0.3
      scene: campus,buildings
  sweep:
    dir: outputs/experiments/gmm_fading/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  run:
    dir: outputs/experiments/gmm_fading/${now:%Y-%m-%d_%H-%M-%S}

run:
  seeds: [0, 1, 2, 3, 4]
  episodes: 5
  keep_map: true
  change_task: true
  task: null
  start: null
