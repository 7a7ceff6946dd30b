"""The arm's joint states and torque commands as messages <-> numpy: what sim_node publishes and takes, and what
primitives_node, policy_node and camera_node read.

A joint state names exactly the 7 arm joints (qdp_common.core.robot.ARM_JOINTS) in order; a torque command is a
JointState with the 7 efforts, stamped with the sim time of the joint state it answers (sim_node applies it to
the step that starts there).
"""

from __future__ import annotations

import numpy as np
from sensor_msgs.msg import JointState

from qdp_common.core.robot import ARM_JOINTS
from qdp_common.ros.convert import WORLD_FRAME, MessageError, ns_from_time, time_from_ns


def joint_state_msg(stamp_ns: int, q_rad: np.ndarray, dq_rad_s: np.ndarray, effort_nm: np.ndarray) -> JointState:
    """sensor_msgs/JointState of the 7 arm joints: position [rad], velocity [rad/s], effort [N m]."""
    msg = JointState(name=list(ARM_JOINTS), position=np.asarray(q_rad, float).tolist(),
                     velocity=np.asarray(dq_rad_s, float).tolist(), effort=np.asarray(effort_nm, float).tolist())
    msg.header.stamp = time_from_ns(stamp_ns)
    msg.header.frame_id = WORLD_FRAME
    return msg


def joint_state_arrays(msg: JointState) -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp [ns], (7,) q [rad], (7,) dq [rad/s]) of a joint state of the arm."""
    _check_names(msg)
    if len(msg.position) != 7 or len(msg.velocity) != 7:
        raise MessageError(f"joint state needs 7 positions and velocities, got {len(msg.position)} and "
                           f"{len(msg.velocity)}")
    return ns_from_time(msg.header.stamp), np.array(msg.position, dtype=float), np.array(msg.velocity, dtype=float)


def torque_command_msg(stamp_ns: int, torque_nm: np.ndarray) -> JointState:
    """A torque command: JointState with the 7 arm joints' effort [N m], stamped with the sim time of the
    joint state it answers (the sim applies it to the step that starts there)."""
    msg = JointState(name=list(ARM_JOINTS), effort=np.asarray(torque_nm, float).tolist())
    msg.header.stamp = time_from_ns(stamp_ns)
    return msg


def torque_command_arrays(msg: JointState) -> tuple[int, np.ndarray]:
    """(stamp [ns], (7,) finite torques [N m]) of a torque command; MessageError if malformed."""
    _check_names(msg)
    tau = np.array(msg.effort, dtype=float)
    if tau.shape != (7,) or not np.all(np.isfinite(tau)):
        raise MessageError(f"torque command needs 7 finite efforts [N m], got {list(msg.effort)}")
    return ns_from_time(msg.header.stamp), tau


def _check_names(msg: JointState) -> None:
    if list(msg.name) != list(ARM_JOINTS):
        raise MessageError(f"joint names {list(msg.name)} do not match the arm's {list(ARM_JOINTS)}")
