# @package method.additions
# ablation_additions: a stall goes straight to the coverage leg.
stall_unchecked: false
