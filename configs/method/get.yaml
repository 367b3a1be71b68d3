# GET (paper): experienced search first when a task map or labelled regions exist, then
# reasoning search (DoUT), with the coverage fallback. get_jax.search.get.GetStrategy.
name: get
experienced: true  # Eq. (1) over task-map components, else Eq. (2) over labelled regions
reasoning: true  # DoUT decisions (false: coverage only)
coverage_fallback: true
coverage_threshold: 0.85  # explored fraction that switches to the coverage tour
stall_decisions: 3  # this many decisions in a row without a reachable local target = stall
coverage_min_area_m2: 6.0  # unexplored regions smaller than this are not toured
coverage_max_regions: 12
coverage_visit_radius_m: 4.0  # a region counts as covered when the robot is this close
experienced_visit_radius_m: 6.0  # a tour target counts as checked when the robot is this close
experienced_min_region_cells: 4
experienced_max_regions: 12  # Eq. (2) tours the largest regions only
fade_radius_m: 6.0  # components within this of a checked, empty target fade
update_task_map: true  # after a success, record the target in the task map and save it
approach_candidates: true  # drive to unidentified detections of the target class first (search.candidates)
# keep the current local target until this close, then decide again: about v_max times a model
# cycle's latency (2.4 s, configs/sensor/latency.yaml), so the next target arrives as the robot
# reaches this one (at 1.0 it stood still through every model decision: campus 0.75 m/s mean).
# In the buildings 1.0 is better (seeds 0-19: 20/20 found against 18/20 at 2.5; a decision 2.5 m
# before a door or junction is taken before the robot sees round it): docs/experiments.md
commit_distance_m: 2.5
# an approach to a candidate (or a recovery) drops the committed local target: it was chosen
# from a pose left behind, and driving back to it cost the campus' failing seeds minutes
recommit_after_interrupt: true
# exploration progress per metre driven (corridors and open campus judged alike): less than
# stall_min_gain_m2_per_m newly mapped m² (known cells of the 2-D grid) per m over the last
# stall_window_m of reasoning = the robot wanders over mapped ground -> the coverage tour
# covers stall_coverage_legs regions
stall_window_m: 40.0
stall_min_gain_m2_per_m: 2.0
# ... or at least stall_max_revisit_share of that window driven through stall_cell_m path cells
# first entered more than stall_revisit_after_m earlier (loops over the same roads, junctions)
stall_cell_m: 5.0
stall_revisit_after_m: 30.0
stall_max_revisit_share: 0.7  # > 1 switches this rule off
stall_coverage_legs: 1
# a stall first goes to the nearest region of the semantic map labelled with the target class
# that the path never came within unchecked_seen_m of and no checked object is at (cars seen by
# the LiDAR far off); only when there is none, the coverage leg
stall_unchecked_goal: true
unchecked_min_cells: 10
unchecked_seen_m: 12.0
unchecked_visit_m: 8.0
# semantic context of target-class detections ("" = off): in the buildings scene a door nearest
# to another building's sign is not approached; scenes without sign_building_* classes are
# unaffected (no region matches)
candidate_context_pattern: "sign_building_{instance_prefix}"
candidate_context_min_cells: 10  # smaller labelled regions are segmentation noise
candidate_context_radius_m: 60.0
# the target's own context region (building A's sign for A-105), once mapped, is driven to first
context_goal: true
context_goal_min_cells: 3
context_reached_m: 12.0
# the Proposer is shown the objects of the target class already checked (seen up close, not the
# target): their histogram share moves to class checked_<class>, grey in a VLM's image
# (get_jax.search.checked); a detection within checked_match_m of a checked position is that one
mark_checked: true
checked_match_m: 2.5
# searched ground shown to the Proposer: the ground within mark_searched_m of the path so far
# (capped at the detector's identification range: campus 20 m, buildings 4 m) moves to class
# `searched` and is darkened in a VLM's image (get_jax.search.checked.SearchedArea); 0 = off
mark_searched_m: 20.0
