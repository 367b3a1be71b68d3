# A tiny campus-like world for CI tests (two blocks, a few agents). SceneSpec fields.
scene: small
size_x_m: 80.0
size_y_m: 50.0
block_size_range_m: [35.0, 40.0]
building_height_range_m: [6.0, 12.0]
parking_fraction: 0.5
n_roadside_vehicles: 2
n_pedestrians: 4
n_moving_vehicles: 2
vehicle_speed_range_mps: [2.5, 4.0]
n_trees: 6
identify_class: vehicle
time_budget_s: 300.0
min_start_distance_m: 15.0
