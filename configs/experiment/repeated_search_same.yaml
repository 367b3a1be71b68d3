# @package _global_
# Paper Table 2, "Experienced Search - Same Task": every method in both scenes, 10 seeds, 4
# episodes per seed with the SAME start and target; the octomap and the task map are kept
# between episodes (run.keep_map). Episode k=0 is a first-time search; the report uses the
# episodes k>=1 (after the task map has learnt the target from the earlier episodes).
#   python -m experiments.search -m +experiment=repeated_search_same
# Small version: ... -m +experiment=repeated_search_same run.seeds=[0] run.episodes=2
# Writes outputs/experiments/repeated_search_same/<date_time>/<job>/ (one job per method x
# scene): episodes.jsonl (field "episode" = k), summary.json (with by_episode_index),
# decisions_<seed>_<k>.jsonl, sequence_<seed>_<k>.npz (GET reasoning decisions),
# episode_<seed>_<k>.png, task_maps_seed<seed>.json, .hydra/{config,overrides}.yaml.
hydra:
  sweeper:
    params:
      method: get,frontier_nearest,frontier_tsp,hierarchical_coverage,semantic_frontier
      scene: campus,buildings
  sweep:
    dir: outputs/experiments/repeated_search_same/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  run:
    dir: outputs/experiments/repeated_search_same/${now:%Y-%m-%d_%H-%M-%S}

run:
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
  episodes: 4
  keep_map: true
  change_task: false
