# Search-agent knobs (get_jax/search/): map stack, motion, mode switches. Paper settings where the
# paper gives them; the rest chosen so an episode runs >= 10x real time on a 2-core CPU.
map:  # get_jax.search.mapstack.MapStackConfig
  band_m: [0.3, 1.3]  # robot height band of the obstacle projection (world z, base at 0)
  octomap_resolution_m: 0.2  # overrides octomap.spec.resolution_m (0.1 m: 8x the blocks)
  octomap_capacity_blocks: 65536  # block pool (512 * (4 + K) B each); capped at the extent
  local_window_m: 40.0  # local obstacle window = ESDF window side
  global_resolution_m: 0.2  # global 2-D grid = roadmap explored raster
  scan_stride: 1  # integrate every k-th scan into the octomap
  point_buckets: [4096, 8192, 16384, 32768, 65536]
  margin_m: 2.0
  z_range_m: [-1.6, 8.0]
motion:  # get_jax.search.motion.MotionConfig
  inflate_radius_m: 0.6  # A* inflation: robot radius 0.35 + cell size + tracking margin
  sample_dt_s: 0.1  # reference sampling of Command.trajectory_xy_m
  refine: true  # B-spline refinement on the ESDF (false: the A* path at v_nominal)
  global_replan_s: 10.0  # the inflated global grid is recomputed at most this often (s)
  waypoint_distance_m: 15.0  # far goals: plan locally to the global path's point this far
  goal_tolerance_m: 0.6  # a goal this close counts as reached
  stuck_window: 4  # cycles over which progress is measured
  stuck_distance_m: 0.4  # less net motion than this over the window (with a goal) = stuck
  backoff_s: 2.0  # recovery: reverse this long
  backoff_mps: 0.3
  block_cycles: 4  # recovery: the blocked direction is avoided for this many decisions
candidates:  # get_jax.search.candidates.CandidateConfig: driving to unidentified detections
  # of the target class (the baselines' rule; GET's addition method.additions.approach_candidates).
  # Farther than max_range_m they are ignored. 80 m, the detector's detect_range_m: any static
  # vehicle the camera reports is worth driving to. At 40 m GET found 23 of 30 campus seeds; the
  # failures included targets seen at 45-77 m for minutes and never approached (seeds 12, 18).
  # At 80 m (with 50 decisions to get there): 28 of 30 (docs/experiments.md, "Candidates up to
  # the detection range")
  max_range_m: 80.0
  visit_radius_m: 15.0  # a candidate within this of a visited point is done (capped at 0.75 x identify range)
  static_m: 1.0  # a detection seen at the same place (within this) twice is static
  max_decisions: 50  # a candidate pursued this long is given up (~100 s: 80 m away)
agent:  # get_jax.search.agent.AgentConfig
  approach_on_identified: true  # plan to the target once the detector identifies it
  checked_range_m: 16.0  # unidentified detections this close are checked (capped at 0.8 x identify range)
  checked_merge_m: 2.0  # checked detections (static, close, not the target) this close: one object
  success_radius_m: 3.0  # stop within this of an identified target (the scene's, if given)
  # a loop of recoveries (stuck_repeats in a row within stuck_repeat_radius_m; 0 = off) gives the
  # goal up (tour target, coverage region, frontier) or approaches the identified target from a
  # quarter turn around
  stuck_repeats: 3
  stuck_repeat_radius_m: 1.5
  max_decisions: 100000
  goal_snap_final_m: 6.0  # tour goals (task-map means, region points) inside obstacles snap this far
