# @package _global_
# ablation_additions: GET as configured (every kept addition as in configs/method/get.yaml).
