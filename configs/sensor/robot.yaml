# Simulated base (get_jax.sim.robot.RobotSpec fields) plus two episode settings.
