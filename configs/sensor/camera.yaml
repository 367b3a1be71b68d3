# Simulated panoramic camera (get_jax.sim.camera.CameraSpec fields). Pixel geometry follows
# get_jax.perception.panorama (heading at the centre column, elevation +90 deg at the top row).
