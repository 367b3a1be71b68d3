# @package method.additions
# ablation_additions: the candidate rule toggled (GET's default keeps it off).
approach_candidates: true
