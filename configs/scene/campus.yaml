# Scene 1 of the paper: outdoor campus, 320 m x 210 m, moving vehicles and pedestrians;
# the task is to find one target vehicle. Keys are get_jax.sim.scene_spec.SceneSpec fields.
scene: campus
size_x_m: 320.0
size_y_m: 210.0
resolution_m: 0.2
block_cells: 8
class_names: [ground, road, sidewalk, lawn, parking, building, roof, vehicle, pedestrian, tree]
road_width_m: 10.0
sidewalk_width_m: 2.5
block_size_range_m: [60.0, 110.0]
building_height_range_m: [6.0, 24.0]
# Parking calibrated to the paper's Table 1, where every method (FAEL, TARE, EFP, Sem) finds the
# target vehicle in 720-910 m at 1 m/s: 20 % of lots are parking, 40 % of stalls taken (80-180
# vehicles). The dense variant, `scene.parking_fraction=0.3 scene.parking_occupancy=0.6` (200-350
# vehicles, each hiding the next from the 0.6 m camera), is harder than the paper's campus: a
# sweep of its lots is longer than the 1500 s budget (our 10-seed runs: 3-4 of 10 found by GET,
# frontier_nearest and frontier_tsp alike).
parking_fraction: 0.2
lawn_fraction: 0.25
parking_occupancy: 0.4
n_roadside_vehicles: 12
vehicle_size_m: [4.5, 1.8, 1.5]
n_pedestrians: 30
n_moving_vehicles: 20
pedestrian_speed_range_mps: [0.8, 1.5]
vehicle_speed_range_mps: [2.5, 6.0]
pedestrian_radius_m: 0.3
pedestrian_height_m: 1.7
target_class: vehicle
# prior over where target vehicles are: mostly parking areas, a few on the roadside
target_prior: {parking: 0.85, roadside: 0.15}
n_trees: 80
identify_class: vehicle
time_budget_s: 1500.0
success_radius_m: 3.0
min_start_distance_m: 60.0
# The target vehicle is named by its appearance (make, colour), which a 360-degree camera resolves
# at a distance: a 4.5 m car spans about 90 px of a 2448 px panorama at 20 m. Every other vehicle
# is reported as "a vehicle" up to the detector's detect_range_m. With the detector's generic 8 m
# (a number plate) a campus of ~300 parked cars is an exhaustive car-by-car search.
identify_range_m: 20.0
