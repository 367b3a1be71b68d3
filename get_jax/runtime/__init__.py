"""Robot runtime: control loop, export bundle, ROS 2 bag I/O."""
