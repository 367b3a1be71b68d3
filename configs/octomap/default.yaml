# Semantic octomap (get_jax/mapping/octomap.py) sized for the demo yard (sim/analytic.demo_scene).
# Load with octomap.config_to_spec_params(cfg.octomap) -> (OctoMapSpec, OctoMapParams).
spec:
  resolution_m: 0.1
  origin_m: [-24.0, -20.0, -1.6]  # world corner of voxel (0, 0, 0); a multiple of resolution_m
  extent_m: [48.0, 40.0, 9.6]  # rounded up to whole 8^3-voxel blocks
  n_classes: 5  # K: the scene's class list (demo yard: ground, building, vehicle, tree, pole)
  capacity_blocks: 12288  # block pool; 512 * (4 + K) bytes each
  window_blocks: [64, 64, 12]  # per-scan window around the sensor (blocks per axis)
  max_blocks_per_scan: 16384
  buckets: [4096, 16384, 65536]  # scans are padded to the smallest bucket that holds them
  chunk_rays: 512
  group_blocks: 512  # keeps the kernel's temporaries under 32 MB (see OctoMapSpec)
  prune: true
params:
  prob_hit: 0.7
  prob_miss: 0.4
  clamp_min: 0.1192
  clamp_max: 0.971
  max_range_m: 20.0  # rays longer than this mark free space only (-1: unlimited)
  class_hit_step: 3  # int8 units of class_unit_logodds
  class_other_step: 1
  class_miss_step: 2
  class_min: -10
  class_max: 10
  class_unit_logodds: 0.25
