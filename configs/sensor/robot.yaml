# Simulated base (get_jax.sim.robot.RobotSpec fields) plus two episode settings.
radius_m: 0.35
height_m: 1.2  # obstacles below this height block the robot (tree canopies and roofs do not)
max_speed_mps: 1.0  # paper: 1.0 m/s
max_reverse_mps: 0.3
max_omega_radps: 1.0  # paper: 1 rad/s
max_accel_mps2: 1.0  # paper: 1 m/s^2
max_alpha_radps2: 3.0
control_dt_s: 0.05
k_x: 1.0
k_y: 2.0
k_yaw: 2.0
max_collisions: 0  # > 0: the episode fails after this many collisions
explore_radius_m: 15.0  # ground-truth explored area: line of sight within this radius
