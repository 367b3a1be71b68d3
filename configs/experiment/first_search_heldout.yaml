# @package _global_
# Paper Table 1 on held-out seeds: first_search (every method, both scenes, one episode per seed)
# on seeds 100-129, which no design choice was made on (issue 19: choices on seeds 0-29).
#   python -m experiments.search -m +experiment=first_search_heldout
# Small version: ... -m +experiment=first_search_heldout run.seeds=[100,101] hydra.launcher.n_jobs=2
# Writes outputs/experiments/first_search_heldout/<date_time>/<job>/ (the files of first_search).
defaults:
  - first_search

hydra:
  sweep:
    dir: outputs/experiments/first_search_heldout/${now:%Y-%m-%d_%H-%M-%S}
  run:
    dir: outputs/experiments/first_search_heldout/${now:%Y-%m-%d_%H-%M-%S}

run:
  seeds: [100, 101, 102, 103, 104, 105, 106, 107, 108, 109, 110, 111, 112, 113, 114, 115, 116,
          117, 118, 119, 120, 121, 122, 123, 124, 125, 126, 127, 128, 129]
