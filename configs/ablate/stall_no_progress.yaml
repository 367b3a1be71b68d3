# @package method.additions
# ablation_additions: wandering over mapped ground is not a stall.
stall_no_progress: false
