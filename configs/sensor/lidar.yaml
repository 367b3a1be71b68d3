# Simulated LiDAR like the Livox Mid-360 (get_jax.sim.lidar.LidarSpec fields).
