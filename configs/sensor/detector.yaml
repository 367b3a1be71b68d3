# Target detector (get_jax.sim.detector.DetectorSpec fields).
