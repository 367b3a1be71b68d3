"""Maps: semantic occupancy octomap, ESDF window, sparse roadmap."""
