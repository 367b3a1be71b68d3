# @package method.additions
# ablation_additions: the Proposer is not shown the ground already searched.
mark_searched_m: 0.0
