# Latency model of one decision cycle (get_jax.sim.episode.LatencySpec); defaults = paper Table 3.
