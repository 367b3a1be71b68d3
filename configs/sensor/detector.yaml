# Target detector (get_jax.sim.detector.DetectorSpec fields).
identify_range_m: 8.0  # the target instance (vehicle, classroom door sign) is identified only this close
detect_range_m: 80.0  # generic detections ("a vehicle", "a door") up to this range
min_pixels: 4  # visible (unoccluded) pixels needed
