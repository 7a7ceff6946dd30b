"""ROS-free parts of the command line: ament index look-ups, YAML <-> message fields, bag info."""
