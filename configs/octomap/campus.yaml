# Semantic octomap at campus scale: 320 m x 210 m x 8 m at 0.1 m (configs/scene/campus.yaml).
# Index: top 50 x 33 x 2 superblocks of 8^3 blocks (13 kB) + 2 KiB per page in use (one per
# observed superblock, at most 3,300: 6.8 MB); pool 256k blocks x 512 x (4 + 10) B = 1.84 GB
# (a 1 km drive at max range 20 m used 225k: benchmarks/bench_octomap_memory_campus_drive).
defaults:
  - schema  # get_jax.schemas: keys, types, ranges and the defaults
  - _self_
spec:
  origin_m: [0.0, 0.0, -1.6]  # the sim campus world spans [0, 320] x [0, 210] m
  extent_m: [320.0, 210.0, 9.6]  # z -1.6..8 m; rays leaving it are clipped at its border
  n_classes: 10  # configs/scene/campus.yaml class_names
  capacity_blocks: 256000
  window_blocks: [56, 56, 12]  # covers a scan cut at max_range_m = 20 m around the sensor
  buckets: [4096, 16384, 32768, 65536]
params:
  max_range_m: 20.0  # longer rays mark free space only (memory: see the campus-drive bench)
