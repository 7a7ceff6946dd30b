"""PyBullet simulation of the Franka Panda and the cloth, with its ROS node."""
