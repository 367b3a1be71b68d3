# Latency model of one decision cycle (get_jax.sim.episode.LatencySpec); defaults = paper Table 3.
segmentation_ms: 1850.0
semantic_match_ms: 6.9
network_ms: 43.0
model_response_ms: 528.0
trajectory_ms: 8.6
jitter_fraction: 0.0  # each part scaled by 1 + U(-j, j) per cycle
