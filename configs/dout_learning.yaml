# Primary config of experiments/dout_learning.py: the DoUT loop with the simulated proposer over a
# recorded decision sequence, learning on vs off (paper Fig. 6 shape), plus the DoT baseline's
# model calls per task (paper Fig. 4 shape).
#   python -m experiments.dout_learning
#   python -m experiments.dout_learning sequence.path=outputs/recorded/run1.npz out_dir=outputs/x
defaults:
  - proposer: simulated
  - evaluator: paper
  - logger: none  # wandb_offline / wandb: experiments/logger.py (curves, plots, files)
  - _self_

out_dir: outputs/dout_learning   # PNG, CSV, JSONL records and summary.json land here
sequence:
  path: null              # a recorded sequence (.npz, get_jax/dout/sequence.py); null: synthetic
  seed: 0                 # synthetic sequence (documented as synthetic in the outputs)
  scene: campus           # campus | buildings
  num_tasks: 30
  decisions_per_task: 5
  images: false           # synthetic: also render a labelled panorama per decision (VLM proposers)
# in-context learning on / off (a real or replayed model: off = no Evaluator feedback in the prompt)
variants: [learning_on, learning_off]
loop:
  max_mandatory_retries: 3
  decision_budget_s: null
  max_reply_chars: 8000
memory:
  max_evaluations: 3
  max_mandatory: 3
dot: true                 # also run the DoT baseline (calls per decision, tasks to convergence)
dot_config:
  critique_learning_rate: 0.3
  format_learning: 0.85
  accept_tau: 0.85
  max_critic_rounds: 3
probe_decision: 0         # Fig. 5 probe: this decision's panorama is re-ranked every probe_every
probe_every: 5
smooth: 10                # rolling-mean window (decisions) of the plotted curves

hydra:
  run:
    dir: ${out_dir}/hydra/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
