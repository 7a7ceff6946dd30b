"""Learned primitive and parameter selection policy (DQN) and its ROS node."""
