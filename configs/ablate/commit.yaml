# @package method.additions
# ablation_additions: no commitment to the local target (a DoUT decision every cycle).
commit_distance_m: 0.0
