"""The robot as every side of the graph names it: the simulator, the controller, the self-filter and the nodes.

No physics engine here: the simulated Panda (qdp_franka_sim.core.panda) and the nodes a real cell keeps
(primitives_node, policy_node) both import these names from this one place.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

JointPrefix = Literal["panda", "fr3"]
JOINT_PREFIXES: tuple[str, ...] = ("panda", "fr3")
"""The robots' joint name prefixes: `panda` (the example-robot-data URDF, franka_ros2's Humble-era release) and
`fr3` (franka_ros2's Jazzy release, which drives an FR3)."""


def arm_joint_names(prefix: str = "panda") -> tuple[str, ...]:
    """The arm's 7 joints, base to flange, named `<prefix>_joint1` .. `<prefix>_joint7`."""
    _check_prefix(prefix)
    return tuple(f"{prefix}_joint{i}" for i in range(1, 8))


def finger_joint_names(prefix: str = "panda") -> tuple[str, str]:
    """The Franka Hand's two finger joints, `<prefix>_finger_joint1` and `<prefix>_finger_joint2`."""
    _check_prefix(prefix)
    return f"{prefix}_finger_joint1", f"{prefix}_finger_joint2"


def _check_prefix(prefix: str) -> None:
    if prefix not in JOINT_PREFIXES:
        raise ValueError(f"joint prefix {prefix!r} is not one of {list(JOINT_PREFIXES)}")


ARM_JOINTS = arm_joint_names("panda")
"""The arm's 7 joints, base to flange, as the example-robot-data URDF names them."""
FINGER_JOINTS = finger_joint_names("panda")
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


@dataclass(frozen=True)
class JointNaming:
    """How the robot's `joint_states` name its joints (the `robot.*` parameters of the nodes that read or publish
    them)."""

    joint_prefix: JointPrefix = "panda"
    """Joint name prefix: `panda` (panda_joint1..7, panda_finger_joint1/2) or `fr3` (fr3_joint1..7,
    fr3_finger_joint1/2, as franka_ros2's Jazzy release names an FR3's)."""

    @property
    def arm(self) -> tuple[str, ...]:
        """The 7 arm joint names, base to flange."""
        return arm_joint_names(self.joint_prefix)

    @property
    def fingers(self) -> tuple[str, str]:
        """The two finger joint names."""
        return finger_joint_names(self.joint_prefix)
