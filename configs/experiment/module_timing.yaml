# @package _global_
# Paper Table 3 (time per module): GET episodes in both scenes, 3 seeds. The data is the
# per-decision "wall_ms" of decisions_<seed>_<k>.jsonl (label_points_ms, segment_stats_ms,
# perception_ms, octomap_ms, projection_ms, roadmap_ms, esdf_ms, astar_ms, trajectory_ms,
# model_ms, evaluator_ms, decide_ms, cycle_ms); the report averages them over decisions,
# leaving out each module's first timings of each run (JAX compilation; report --timing-skip).
#   python -m experiments.search -m +experiment=module_timing
# Small version: ... -m +experiment=module_timing run.seeds=[0]
# Writes outputs/experiments/module_timing/<date_time>/<job>/ (one job per scene): the files of
# first_search (episodes.jsonl, summary.json, decisions_*.jsonl, ...). Timings depend on the
# machine and on what else runs on it: use hydra.launcher.n_jobs=1 for clean figures.
defaults:
  - override /method: get

hydra:
  sweeper:
    params:
      scene: campus,buildings
  launcher:
    n_jobs: 1  # one job at a time: the module timings are not shared with a parallel job
  sweep:
    dir: outputs/experiments/module_timing/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  run:
    dir: outputs/experiments/module_timing/${now:%Y-%m-%d_%H-%M-%S}

search:
  map:
    time_stages: true  # the map step's stages one by one, each timed (the same maps)

run:
  seeds: [0, 1, 2]
  episodes: 1
  change_task: false
