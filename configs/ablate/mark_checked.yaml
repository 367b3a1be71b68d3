# @package method.additions
# ablation_additions: the Proposer is not shown the objects already checked.
mark_checked: false
