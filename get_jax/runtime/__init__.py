"""Robot runtime: control loop, export bundle, ROS 2 bag I/O.

- ``loop``: :class:`~get_jax.runtime.loop.SearchRuntime` (``step(observation) -> command``,
  decisions off the control thread, watchdog, clean shutdown);
- ``bundle``: the ``jax.export`` bundle (``export_bundle``, ``load_bundle``) for the robot;
- ``rosbag_io``: ROS 2 bags of observations (rosbags, no ROS install);
- ``bag_replay``: a simulated episode recorded as a bag, and a bag replayed through the runtime.

The submodules are imported on use (``from get_jax.runtime.loop import SearchRuntime``), so
loading one does not pull in the others' dependencies.
"""
