# @package _global_
# Task maps with and without fading when the target moves between tasks: GET on the campus,
# repeated search with run.move_target=true (every episode after the first looks for the same
# vehicle from the same start, and the vehicle has traded places with another of its tag:
# Scene.moved_task), octomap and task map kept, 5 episodes per seed, 5 seeds,
# memory.params.fade_rate 0.0 (no fading: a searched-and-empty component keeps its weight) vs
# 0.3 (configs/memory/default.yaml) and 0.9 (a strong fade: does fading act at any rate?). The
# report compares path length and time over the episodes k>=1, and whether the tours differ. Campus only: the buildings scene's targets are classrooms, which do not move.
#   python -m experiments.search -m +experiment=gmm_fading
# Small version: ... -m +experiment=gmm_fading run.seeds=[0] run.episodes=2
# Writes outputs/experiments/gmm_fading/<date_time>/<job>/ (one job per fade_rate): the files
# of repeated_search_same (episodes.jsonl records carry "move_target": true and each episode's
# "target_xy_m"; task_maps_seed<seed>.json holds the faded task maps).
defaults:
  - override /method: get

hydra:
  sweeper:
    params:
      memory.params.fade_rate: 0.0,0.3,0.9
      scene: campus
  sweep:
    dir: outputs/experiments/gmm_fading/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  run:
    dir: outputs/experiments/gmm_fading/${now:%Y-%m-%d_%H-%M-%S}

run:
  seeds: [0, 1, 2, 3, 4]
  episodes: 5
  keep_map: true
  change_task: false
  move_target: true
  task: null
  start: null
