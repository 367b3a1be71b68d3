"""Planning: A*, TSP tours, local-target rules, B-spline trajectory refinement."""
