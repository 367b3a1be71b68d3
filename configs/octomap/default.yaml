# Semantic octomap (get_jax/mapping/octomap.py) sized for the demo yard (sim/analytic.demo_scene).
# Load with octomap.config_to_spec_params(cfg.octomap) -> (OctoMapSpec, OctoMapParams).
defaults:
  - schema  # get_jax.schemas: keys, types, ranges and the defaults
  - _self_
spec:
  origin_m: [-24.0, -20.0, -1.6]  # world corner of voxel (0, 0, 0); a multiple of resolution_m
  extent_m: [48.0, 40.0, 9.6]  # rounded up to whole 8^3-voxel blocks
  n_classes: 5  # K: the scene's class list (demo yard: ground, building, vehicle, tree, pole)
  capacity_blocks: 12288  # block pool; 512 * (4 + K) bytes each
  window_blocks: [64, 64, 12]  # per-scan window around the sensor (blocks per axis)
  max_blocks_per_scan: 16384
  buckets: [4096, 16384, 65536]  # scans are padded to the smallest bucket that holds them
params:
  max_range_m: 20.0  # rays longer than this mark free space only (-1: unlimited)
