# A tiny campus-like world for CI tests (two blocks, a few agents). SceneSpec fields.
scene: small
size_x_m: 80.0
size_y_m: 50.0
resolution_m: 0.2
block_cells: 8
class_names: [ground, road, sidewalk, lawn, parking, building, roof, vehicle, pedestrian, tree]
road_width_m: 10.0
sidewalk_width_m: 2.5
block_size_range_m: [35.0, 40.0]
building_height_range_m: [6.0, 12.0]
parking_fraction: 0.5
lawn_fraction: 0.25
parking_occupancy: 0.6
n_roadside_vehicles: 2
vehicle_size_m: [4.5, 1.8, 1.5]
n_pedestrians: 4
n_moving_vehicles: 2
pedestrian_speed_range_mps: [0.8, 1.5]
vehicle_speed_range_mps: [2.5, 4.0]
pedestrian_radius_m: 0.3
pedestrian_height_m: 1.7
target_class: vehicle
target_prior: {parking: 0.85, roadside: 0.15}
n_trees: 6
identify_class: vehicle
time_budget_s: 300.0
success_radius_m: 3.0
min_start_distance_m: 15.0
