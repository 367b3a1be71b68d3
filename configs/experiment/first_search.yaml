# @package _global_
# Paper Table 1 (first-time search): every method in both scenes over seeds 0-29, one episode
# per seed (no task map yet); design choices are made on these seeds, the table is reported
# again on first_search_heldout (seeds 100-129). Full run (10 sweep points, up to n_jobs at a
# time):
#   python -m experiments.search -m +experiment=first_search
# Small version: ... -m +experiment=first_search run.seeds=[0,1] hydra.launcher.n_jobs=2
# Writes outputs/experiments/first_search/<date_time>/<job>/ (one job per method x scene):
#   episodes.jsonl, summary.json, decisions_<seed>_0.jsonl, sequence_<seed>_0.npz (GET only),
#   episode_<seed>_0.png, task_maps_seed<seed>.json, .hydra/{config,overrides}.yaml;
#   multirun.yaml in the sweep folder. Table: python -m experiments.report <sweep dir> --out <dir>
hydra:
  sweeper:
    params:
      method: get,frontier_nearest,frontier_tsp,hierarchical_coverage,semantic_frontier
      scene: campus,buildings
  sweep:
    dir: outputs/experiments/first_search/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  run:
    dir: outputs/experiments/first_search/${now:%Y-%m-%d_%H-%M-%S}

run:
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23,
          24, 25, 26, 27, 28, 29]
  episodes: 1
  change_task: false
