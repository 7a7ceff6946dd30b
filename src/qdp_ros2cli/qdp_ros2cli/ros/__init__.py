"""The verbs that start DDS: thin rclpy wrappers around the core."""
