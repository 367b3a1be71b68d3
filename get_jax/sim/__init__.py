"""Simulator: procedural worlds, LiDAR and panoramic camera, agents, robot, episodes."""
