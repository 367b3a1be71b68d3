# Panorama geometry, point labelling limits, sensor extrinsics and the VLM image
# (get_jax/perception/panorama.py, render.py). Load with panorama.config_from_dict(cfg.perception).
spec:
  width_px: 2048  # equirectangular columns (the paper's camera: 2448 x 1224)
  height_px: 1024  # rows, elevation +90 deg (top) .. -90 deg (bottom)
  n_segments: 11  # odd: the heading lies in D_5 (paper: 11)
params:
  min_range_m: 0.2  # points nearer the camera get label -1
  max_range_m: 100.0  # points farther get label -1
  min_elevation_rad: -1.5533  # -89 deg: below (the nadir pole) label -1
  max_elevation_rad: 1.5533  # +89 deg: above (the zenith pole) label -1
  obstacle_min_range_m: 0.3  # safety distances ignore returns nearer than this (the robot)
camera:
  # T_body_lidar: LiDAR pose in the body frame (x forward, y left, z up, at the base).
  lidar_xyz_m: [0.0, 0.0, 0.45]
  lidar_rpy_rad: [0.0, 0.0, 0.0]
  # T_lidar_camera: camera-from-LiDAR extrinsics, the camera's pose in the LiDAR frame.
  lidar_camera_xyz_m: [0.0, 0.0, 0.15]
  lidar_camera_rpy_rad: [0.0, 0.0, 0.0]
render:
  out_width_px: 1536  # image sent to the vision-language model
  out_height_px: 768
  fmt: jpeg  # jpeg | png
  quality: 90  # JPEG quality 0..100
