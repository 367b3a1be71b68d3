# Map demo (experiments/map_demo.py): builds a
# semantic octomap of the analytic demo yard from LiDAR scans along a short drive and writes
# map statistics (JSON) and a top-down PNG (labels + occupancy) to the Hydra output folder.
defaults:
  - octomap: default
  - _self_

demo:
  scene: demo_yard  # get_jax.sim.analytic.demo_scene
  n_scans: 8
  start_xy_m: [-10.0, -1.5]  # drive along a straight line, non-grid-aligned
  end_xy_m: [11.3, 2.2]
  sensor_height_m: 1.35
  lidar:
    n_az: 720
    n_el: 20
    el_min_deg: -25.0
    el_max_deg: 30.0
    max_range_m: 40.0  # the sensor's own range (the map cuts at octomap.params.max_range_m)
  band_m: [0.15, 1.6]  # robot height band of the obstacle map
  save_map: true  # also write the map file (octomap_io format)
