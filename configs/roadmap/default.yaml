# Sparse roadmap, explored raster and per-segment areas (get_jax/mapping/roadmap.py).
# Load with roadmap.config_to_spec_params(cfg.roadmap) -> (RoadmapSpec, RoadmapParams).
spec:
  max_nodes: 2048  # node capacity (nodes >= node_spacing_m apart)
  max_edges: 8192  # undirected edge capacity
  neighbors: 6  # nearest nodes tried for new edges
  max_edge_length_m: 3.0  # longest edge
  edge_samples: 32  # collision samples along an edge
  unknown_is_obstacle: false  # unknown cells block edges
  explored_size_cells: [1600, 1050]  # explored raster (320 m x 210 m at 0.2 m: the campus)
  explored_resolution_m: 0.2
  explored_radius_m: 2.0  # explored band half-width around the roadmap
  area_window_cells: 200  # per-segment area window side (40 m at 0.2 m)
  azimuth_bins: 720  # scan free-range profile bins (0.5 deg)
params:
  node_spacing_m: 1.0  # min distance between nodes
  sample_radius_m: 4.0  # free-space node candidates within this radius of the robot
  min_range_m: 0.3  # returns nearer than this are the robot itself
  max_range_m: 20.0  # free-range cap of the scan (half the area window)
  band_z_min_m: 0.1  # obstacle height band above the base
  band_z_max_m: 1.5
