# Evaluator of DoUT with the paper's weights (Sec. Implementation Details): Eq. merge_criteria
#   C_i = w_order*Order(i) + w_safety*C_s,i + w_revisit*C_r,i + w_turn*C_d,i
# w_order is lambda_1, w_safety lambda_2, w_revisit lambda_3, w_turn lambda_4. The keys are
# those of the criteria table (get_jax/dout/advisory.py: one w_<name> per criterion, then the
# criteria's parameters); an unknown key is refused. An optional `criteria: [order, safety,
# revisit, turn, ...]` names another table of registered criteria.
defaults:
  - schema  # get_jax.schemas: keys, types, ranges and the defaults
  - _self_
