# GET (the paper's method), get_jax.search.get.GetStrategy: experienced search first when a task
# map or labelled regions exist, then reasoning search (DoUT), with the coverage fallback. Every
# goal comes from one of these three modes or from a named addition beyond the paper
# (`additions`, each one switch; the module docstring says what each does).
name: get
reasoning: true  # DoUT decisions (false: coverage only)
update_task_map: true  # after a success, record the target in the task map and save it
experienced:  # the tour over earlier finds: Eq. (1) over task-map components, else Eq. (2)
  enabled: true
  visit_radius_m: 6.0  # a tour target counts as searched when the robot is this close
  fade_radius_m: 6.0  # components within this of a searched, empty target fade
  min_region_cells: 4
  max_regions: 12  # Eq. (2) tours the largest regions only
coverage:  # the coverage fallback (paper "Limitations")
  enabled: true
  threshold: 0.85  # explored fraction that switches to the coverage tour
  stall_decisions: 3  # this many decisions in a row without a reachable local target = one leg
  min_area_m2: 6.0  # unexplored regions smaller than this are not toured
  max_regions: 12
  visit_radius_m: 4.0  # a region counts as covered when the robot is this close
additions:  # beyond the paper, each measured (docs/experiments.md)
  approach_candidates: false  # drive to unidentified detections first (search.candidates)
  # keep the local target until this close, then decide again (0 = every cycle): about v_max
  # times a model cycle's latency (2.4 s, configs/sensor/latency.yaml)
  commit_distance_m: 2.5
  stall_no_progress: true  # wandering over mapped ground is a stall (search/progress.py)
  stall_unchecked: true  # a stall goes first to target-class regions the path never came near
  mark_checked: true  # the Proposer is shown the objects of the target class already checked
  mark_searched_m: 20.0  # ... and the ground within this of the path as searched (0 = off)
