"""qdp's `ros2` command line for the pip install (a ros2cli subset on rclpy and rosbags)."""
