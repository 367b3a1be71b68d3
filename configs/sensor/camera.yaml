# Simulated panoramic camera (get_jax.sim.camera.CameraSpec fields). Pixel geometry follows
# get_jax.perception.panorama (heading at the centre column, elevation +90 deg at the top row).
width_px: 720  # paper camera 2448 x 1224; the simulator renders smaller by default
height_px: 360
n_segments: 11
max_range_m: 150.0  # farther surfaces are sky / label -1
camera_xyz_m: [0.0, 0.0, 0.6]  # mount in the body frame (perception: LiDAR 0.45 + 0.15)
camera_yaw_rad: 0.0
noise_rate: 0.05  # per-object mislabelling probability per frame (structured noise)
noise_tile_m: 8.0  # unnamed ground (roads, lawns) is mislabelled in tiles of this size
haze_range_m: 200.0
