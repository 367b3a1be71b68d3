"""Experiment entry points (Hydra) and report builders."""
