"""ROS-free core: numpy / pinocchio / torch / pybullet only, never rclpy or *_msgs."""
