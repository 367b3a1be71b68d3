# ESDF window around the robot (get_jax/mapping/esdf.py).
# Load with esdf.config_to_spec_params(cfg.esdf) -> (EsdfSpec, EsdfParams).
spec:
  size_cells: [400, 400]  # (X, Y) window cells; 3 entries for a 3-D window
  resolution_m: 0.1  # must equal the obstacle projection's resolution
  unknown_is_obstacle: true  # unknown (and off-map) cells count as obstacles
params:
  rebuild_distance_m: 2.0  # rebuild once the robot is this far from the window centre
  outside_distance_m: 0.0  # distance of queries outside the window (conservative: "touching")
  max_distance_m: .inf  # |distance| clip; .inf = exact everywhere (a finite value bounds the cost)
