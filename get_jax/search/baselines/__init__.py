"""Baseline exploration strategies sharing the agent's maps, planner and simulator."""
