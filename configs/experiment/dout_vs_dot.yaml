# @package _global_
# Paper Fig. 5 (reasoning iterations of DoT vs DoUT): model calls per reasoning cycle and tasks
# to convergence, with the simulated proposer, over 30 tasks x 5 decisions of a synthetic
# sequence per scene (or a recorded one: sequence.path=<run>/sequence_0_0.npz).
# Primary config: configs/dout_learning.yaml (experiments/dout_learning.py).
#   python -m experiments.dout_learning -m +experiment=dout_vs_dot
# Small version: ... -m +experiment=dout_vs_dot sequence.num_tasks=3 sequence.decisions_per_task=2
# Writes outputs/experiments/dout_vs_dot/<date_time>/<job>/ (one job per scene):
#   calls_per_task.csv/.png (DoUT vs DoT calls per decision per task, tasks to convergence),
#   learning_curve.csv/.png, records_learning_on.jsonl, records_dot.jsonl, summary.json,
#   sequence.npz (the synthetic sequence), .hydra/{config,overrides}.yaml.
defaults:
  - override /hydra/launcher: joblib  # the primary config's default is the sequential one

hydra:
  sweeper:
    params:
      sequence.scene: campus,buildings
  sweep:
    dir: outputs/experiments/dout_vs_dot/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  run:
    dir: outputs/experiments/dout_vs_dot/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false

out_dir: ${hydra:runtime.output_dir}  # each job writes into its own Hydra folder
variants: [learning_on]
dot: true
sequence:
  num_tasks: 30
  decisions_per_task: 5
