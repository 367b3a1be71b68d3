# Simulated LiDAR like the Livox Mid-360 (get_jax.sim.lidar.LidarSpec fields).
points_per_scan: 20000  # full rate ~20k points per scan at 10 Hz
n_elevation_lines: 40  # rays per azimuth column (non-repetitive: phase and jitter per scan)
min_elevation_deg: -7.0
max_elevation_deg: 52.0
min_range_m: 0.1
max_range_m: 40.0  # Mid-360: 40 m at 10 % reflectivity
range_noise_std_m: 0.02
rate_hz: 10.0
ros_style_inf: false  # true: misses are +inf rows (ROS PointCloud2 style)
lidar_xyz_m: [0.0, 0.0, 0.45]  # mount in the body frame (same as configs/perception)
lidar_yaw_rad: 0.0
