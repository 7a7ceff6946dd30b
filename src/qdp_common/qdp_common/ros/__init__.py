"""ROS 2 layer: nodes and message <-> core conversion, nothing else."""
