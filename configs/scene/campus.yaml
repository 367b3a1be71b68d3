# Scene 1 of the paper: outdoor campus, 320 m x 210 m, moving vehicles and pedestrians;
# the task is to find one target vehicle. Keys are get_jax.sim.scene_spec.SceneSpec fields.
# Parking calibrated to the paper's Table 1, where every method (FAEL, TARE, EFP, Sem) finds the
# target vehicle in 720-910 m at 1 m/s: 20 % of lots are parking, 40 % of stalls taken (80-180
# vehicles). The dense variant, `scene.parking_fraction=0.3 scene.parking_occupancy=0.6` (200-350
# vehicles, each hiding the next from the 0.6 m camera), is harder than the paper's campus: a
# sweep of its lots is longer than the 1500 s budget (our 10-seed runs: 3-4 of 10 found by GET,
# frontier_nearest and frontier_tsp alike).
parking_fraction: 0.2
parking_occupancy: 0.4
identify_class: vehicle
min_start_distance_m: 60.0
# The target vehicle is named by its appearance (make, colour), which a 360-degree camera resolves
# at a distance: a 4.5 m car spans about 90 px of a 2448 px panorama at 20 m. Every other vehicle
# is reported as "a vehicle" up to the detector's detect_range_m. With the detector's generic 8 m
# (a number plate) a campus of ~300 parked cars is an exhaustive car-by-car search.
identify_range_m: 20.0
