# @package _global_
# Task maps with and without fading when the target's place is out of date: GET on the campus,
# repeated search with run.move_target=true. Every episode looks for the same vehicle from the
# same start; episode 0 finds it at its own place, and from run.move_from_episode on it stands
# at one other place of its tag at least run.move_min_distance_m away (Scene.moved_task, drawn
# once per seed), so the task map remembers a place where it no longer is. Octomap and task
# map kept, 4 episodes per seed, 10 seeds; memory.params.fade_rate 0.0 (no fading: a
# searched-and-empty component keeps its weight) vs 0.3 (configs/memory/default.yaml) and 0.9
# (a strong fade). From the episode after the move on, a tour can visit both the old and the
# new place: fading the old one when it is found empty moves weight to the new one (Eq. (1)
# orders the tour by weight), which is what fading is for. The report compares path length
# and time over the moved target's episodes, and the tours.
# Campus only: the buildings scene's targets are classrooms, which do not move.
#   python -m experiments.search -m +experiment=gmm_fading
# Small version: ... -m +experiment=gmm_fading run.seeds=[0] run.episodes=2
# Writes outputs/experiments/gmm_fading/<date_time>/<job>/ (one job per fade_rate): the files
# of repeated_search_same (episodes.jsonl records carry "move_target": true, "target_moved" and
# each episode's "target_xy_m"; task_maps_seed<seed>.json holds the faded task maps).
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
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
  episodes: 4
  keep_map: true
  change_task: false
  move_target: true
  task: null
  start: null
