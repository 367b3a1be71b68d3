"""Experience: task probability maps (GMM layers) and their persistence."""
