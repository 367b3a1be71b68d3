# Baseline: frontier utility U = G (1 + semantic_weight S) / (L + cost_offset_m), S = area of
# target-related labels of the semantic octomap near the viewpoint (after Sem, Papatheodorou et
# al. 2023). get_jax.search.baselines.SemanticFrontier; keys = SemanticFrontierConfig fields.
defaults:
  - schema_semantic_frontier  # get_jax.schemas (keys, types, ranges, defaults)
  - _self_
frontier:
  split_m: 6.0
related_classes:  # target class -> classes of the label map that count as related
  vehicle: [vehicle, parking]
  door: [door, door_sign, corridor]
