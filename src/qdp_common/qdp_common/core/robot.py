"""The robot as every side of the graph names it: the simulator, the controller, the self-filter and the nodes.

No physics engine here: the simulated Panda (qdp_franka_sim.core.panda) and the nodes a real cell keeps
(primitives_node, policy_node) both import these names from this one place.
"""

from __future__ import annotations

from dataclasses import dataclass

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
"""The arm's 7 joints, base to flange, as the example-robot-data URDF names them."""
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
"""The Franka Hand's two finger joints."""
HOME_Q = (0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398)
"""The Franka 'ready' posture [rad] (example-robot-data's reference posture, to 1e-4 rad)."""
FINGER_OPEN_M = 0.01
"""Finger joint position of the pinch grasp [m]: the simulated hand holds its fingers there, and the self-filter
draws them there."""


@dataclass(frozen=True)
class GraspResult:
    """Outcome of a grasp attempt."""

    success: bool
    vertex_id: int
    """Nearest cloth vertex (attached if success)."""
    distance_m: float
    """Distance from the TCP to that vertex [m]."""
