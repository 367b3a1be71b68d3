# Panorama geometry, point labelling limits, sensor extrinsics and the VLM image
# (get_jax/perception/panorama.py, render.py). Load with panorama.config_from_dict(cfg.perception).
defaults:
  - schema  # get_jax.schemas: keys, types, ranges and the defaults
  - _self_
spec:
  width_px: 2048  # equirectangular columns (the paper's camera: 2448 x 1224)
  height_px: 1024  # rows, elevation +90 deg (top) .. -90 deg (bottom)
