# Config of tests/experiments/tiny_job.py: a job that squares x, to exercise the launchers.
x: 1
logger: null  # a configs/logger/ option is added with +logger=... (needs hydra.searchpath)
