"""Cloth perception (masks, coverage, pixel/world conversion) and its ROS node."""
