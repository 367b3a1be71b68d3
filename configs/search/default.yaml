# Search-agent knobs (get_jax/search/): map stack, motion, mode switches. Paper settings where the
# paper gives them; the rest chosen so an episode runs >= 10x real time on a 2-core CPU.
defaults:
  - schema  # get_jax.schemas: keys, types, ranges and the defaults
  - _self_
map:  # get_jax.search.mapstack.MapStackConfig
  octomap_resolution_m: 0.2  # overrides octomap.spec.resolution_m (0.1 m: 8x the blocks)
  octomap_capacity_blocks: 65536  # block pool (512 * (4 + K) B each); capped at the extent
