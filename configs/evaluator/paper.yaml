# Evaluator of DoUT with the paper's weights (Sec. Implementation Details): Eq. merge_criteria
#   C_i = w_order*Order(i) + w_safety*C_s,i + w_revisit*C_r,i + w_turn*C_d,i
# w_order is lambda_1, w_safety lambda_2, w_revisit lambda_3, w_turn lambda_4. The keys are
# those of the criteria table (get_jax/dout/advisory.py: one w_<name> per criterion, then the
# criteria's parameters); an unknown key is refused. An optional `criteria: [order, safety,
# revisit, turn, ...]` names another table of registered criteria.
num_segments: 11
w_order: 2.5
w_safety: 10.0
w_revisit: 3.0
w_turn: 1.5
d_safe_m: 1.0
# "raise": a NaN input is an error; "last": segments with NaN inputs are ranked last (recorded).
nan_policy: raise
