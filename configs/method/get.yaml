# GET (the paper's method), get_jax.search.get.GetStrategy: experienced search first when a task
# map or labelled regions exist, then reasoning search (DoUT), with the coverage fallback. Every
# goal comes from one of these three modes; `additions` switches the behaviours beyond the paper
# (the module docstring says what each does).
defaults:
  - schema_get  # get_jax.schemas (keys, types, ranges, defaults)
  - _self_
