# Semantic octomap at campus scale: 320 m x 210 m x 8 m at 0.1 m (configs/scene/campus.yaml).
# Dense index 400 x 263 x 10 blocks (4.2 MB); pool 160k blocks x 512 x (4 + 10) B = 1.15 GB.
spec:
  resolution_m: 0.1
  origin_m: [-160.0, -105.0, -2.0]
  extent_m: [320.0, 210.0, 8.0]
  n_classes: 10  # configs/scene/campus.yaml class_names
  capacity_blocks: 160000
  window_blocks: [80, 80, 10]  # covers a scan cut at max_range_m = 30 m around the sensor
  max_blocks_per_scan: 32768
  buckets: [4096, 16384, 32768, 65536]
  chunk_rays: 512
  group_blocks: 1024
  prune: true
params:
  prob_hit: 0.7
  prob_miss: 0.4
  clamp_min: 0.1192
  clamp_max: 0.971
  max_range_m: 30.0
  class_hit_step: 3
  class_other_step: 1
  class_miss_step: 2
  class_min: -10
  class_max: 10
  class_unit_logodds: 0.25
