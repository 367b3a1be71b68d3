# @package _global_
# Paper Table 2, "Experienced Search - Changed Task": every method in both scenes, 10 seeds, 4
# episodes per seed in the same world; every episode after the first draws a NEW start and a
# NEW target from the scene's priors (run.change_task), with the octomap and task map kept.
# Episode k=0 is a first-time search; the report uses the episodes k>=1 (after the task map has
# learnt from the earlier episodes' targets).
#   python -m experiments.search -m +experiment=repeated_search_changed
# Small version: ... -m +experiment=repeated_search_changed run.seeds=[0] run.episodes=2
# Writes outputs/experiments/repeated_search_changed/<date_time>/<job>/ (one job per method x
# scene): the same files as repeated_search_same (episodes.jsonl records carry "episode",
# "task" and "change_task": true).
hydra:
  sweeper:
    params:
      method: get,frontier_nearest,frontier_tsp,hierarchical_coverage,semantic_frontier
      scene: campus,buildings
  sweep:
    dir: outputs/experiments/repeated_search_changed/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  run:
    dir: outputs/experiments/repeated_search_changed/${now:%Y-%m-%d_%H-%M-%S}

run:
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
  episodes: 4
  keep_map: true
  change_task: true
  task: null
  start: null
