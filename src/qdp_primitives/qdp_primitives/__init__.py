"""Pick-and-place, drag and dynamic cloth primitives under Cartesian impedance control, with their ROS action server."""
