"""Simulator: procedural worlds, LiDAR and panoramic camera, agents, robot, episodes.

It stands in for the paper's robot so every experiment runs offline and reproducibly (DESIGN
§4.7). Modules:

- ``worlds``: the 2.5-D column map (ground class per cell + sparse height intervals, coarse
  max-height blocks) and its builder; ``scene_spec``: ``SceneSpec`` (``configs/scene/*.yaml``);
  ``scene``: ``generate(spec, seed) -> Scene`` (world + agents + targets), ``Task``;
  ``campus`` (Scene 1), ``buildings`` (Scene 2); ``agents``: pedestrians and vehicles on lane
  loops (analytic primitives).
- ``raycast``: exact column ray casting (numba); ``lidar``: Mid-360-like scans; ``camera``:
  equirectangular RGB + semantic mask with structured noise (pixel geometry of
  ``get_jax.perception.panorama``); ``detector``: target identification range.
- ``robot``: unicycle with limits, trajectory tracker, collisions; ``episode``: ``Episode``
  (``reset(seed, task, start)``, ``step(command) -> Observation``), latency model (Table 3),
  ``make_episode`` / ``episode_from_config``; ``metrics``: geodesic shortest path (SPL),
  explored fraction, ``spl``; ``render``: top-down pictures (``python -m get_jax.sim.render``).
- ``analytic``: small analytic scenes with an exact caster (test reference).

Quick start::

    from get_jax.sim.episode import make_episode
    from get_jax.types import Command

    ep = make_episode("campus", seed=0)          # configs/scene/campus.yaml + configs/sensor
    obs = ep.reset(seed=1)                       # target drawn from the scene's prior
    obs = ep.step(Command(time_s=obs.time_s, v_mps=1.0))
    ep.info.summary()                            # success, path, time, SPL term, collisions...
"""
