# Scene 2 of the paper: four connected semi-open buildings A-D, 200 m x 100 m;
# the task is to find one classroom (e.g. "A-105"). Keys are SceneSpec fields.
scene: buildings
size_x_m: 200.0
size_y_m: 100.0
class_names: [ground, lawn, corridor, walkway, floor, wall, roof, pillar, door, door_sign, tree,
  pedestrian, sign_building_A, sign_building_B, sign_building_C, sign_building_D]
n_pedestrians: 8
n_moving_vehicles: 0
pedestrian_speed_range_mps: [0.6, 1.3]
# the classroom is identified by its door sign, readable only near the door
target_class: door
target_noun: classroom  # the task: "Find the target classroom A-105."
# prior over the building that holds the target classroom (tags A-D)
target_prior: {A: 0.4, B: 0.3, C: 0.2, D: 0.1}
n_trees: 40
identify_class: door_sign
time_budget_s: 900.0
success_radius_m: 2.5
identify_range_m: 4.0  # door signs are read only near the door
