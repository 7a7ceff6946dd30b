"""Shared ROS-free helpers of qdp: config loading, repository paths, localhost DDS settings."""
