# @package search.agent
# ablation_additions: a loop of recoveries does not give the goal up.
stuck_repeats: 0
