"""The arm's joint states and torque commands as messages <-> numpy: what sim_node publishes and takes, and what
primitives_node, policy_node and camera_node read.

Joint states are read by name, as a real cell publishes them: in any order, other joints (the fingers, a second
arm) ignored, the 7 arm joints `<prefix>_joint1..7` required (prefix `panda` or `fr3`: qdp_common.core.robot). A
missing arm joint is a MessageError naming it and what is expected. sim_node's `joint_states` carry the two finger
joints too, as franka_ros2's merged `/joint_states` does; its 1 kHz `control/joint_state` carries the arm's 7, as
franka_ros2's `franka/joint_states` does. A torque command is a JointState with the 7 arm joints' efforts, stamped
with the sim time of the joint state it answers (sim_node applies it to the step that starts there).
"""

from __future__ import annotations

import numpy as np
from sensor_msgs.msg import JointState

from qdp_common.core.robot import JOINT_PREFIXES, arm_joint_names, finger_joint_names
from qdp_common.ros.convert import WORLD_FRAME, MessageError, ns_from_time, time_from_ns


def joint_state_msg(stamp_ns: int, q_rad: np.ndarray, dq_rad_s: np.ndarray, effort_nm: np.ndarray,
                    prefix: str = "panda", finger_m: float | None = None) -> JointState:
    """sensor_msgs/JointState of the 7 arm joints named with `prefix`: position [rad], velocity [rad/s], effort
    [N m]; with `finger_m`, the two finger joints follow at that position [m] (at rest, no effort)."""
    names = list(arm_joint_names(prefix))
    q, dq, tau = (np.asarray(a, float).tolist() for a in (q_rad, dq_rad_s, effort_nm))
    if finger_m is not None:
        names += finger_joint_names(prefix)
        q, dq, tau = q + [float(finger_m)] * 2, dq + [0.0, 0.0], tau + [0.0, 0.0]
    msg = JointState(name=names, position=q, velocity=dq, effort=tau)
    msg.header.stamp = time_from_ns(stamp_ns)
    msg.header.frame_id = WORLD_FRAME
    return msg


def joint_positions(msg: JointState, prefix: str = "panda") -> np.ndarray:
    """(7,) arm joint positions [rad] of a joint state, by name (any order, other joints ignored)."""
    return _by_name(msg, "position", prefix)


def joint_state_arrays(msg: JointState, prefix: str = "panda") -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp [ns], (7,) q [rad], (7,) dq [rad/s]) of a joint state of the arm, by name."""
    return ns_from_time(msg.header.stamp), _by_name(msg, "position", prefix), _by_name(msg, "velocity", prefix)


def torque_command_msg(stamp_ns: int, torque_nm: np.ndarray, prefix: str = "panda") -> JointState:
    """A torque command: JointState with the 7 arm joints' effort [N m], stamped with the sim time of the
    joint state it answers (the sim applies it to the step that starts there)."""
    msg = JointState(name=list(arm_joint_names(prefix)), effort=np.asarray(torque_nm, float).tolist())
    msg.header.stamp = time_from_ns(stamp_ns)
    return msg


def torque_command_arrays(msg: JointState, prefix: str = "panda") -> tuple[int, np.ndarray]:
    """(stamp [ns], (7,) finite torques [N m]) of a torque command, by name; MessageError if malformed."""
    tau = _by_name(msg, "effort", prefix)
    if not np.all(np.isfinite(tau)):
        raise MessageError(f"torque command needs 7 finite efforts [N m], got {list(msg.effort)}")
    return ns_from_time(msg.header.stamp), tau


def _by_name(msg: JointState, field: str, prefix: str) -> np.ndarray:
    """(7,) values of `field` for the arm joints named with `prefix`, base to flange; MessageError naming what is
    missing or malformed."""
    names = arm_joint_names(prefix)
    given = list(msg.name)
    values = getattr(msg, field)
    expected = f"the 7 arm joints {names[0]} .. {names[-1]}"
    missing = [n for n in names if n not in given]
    if missing:
        raise MessageError(f"joint state lacks {', '.join(missing)}: expected {expected} (robot.joint_prefix "
                           f"{prefix!r}, one of {list(JOINT_PREFIXES)}), got names {given}")
    if len(set(given)) != len(given):
        raise MessageError(f"joint state names a joint twice: {given}")
    if len(values) != len(given):
        raise MessageError(f"joint state has {len(given)} names but {len(values)} {field} values: expected one "
                           f"{field} per name for {expected}")
    index = {n: i for i, n in enumerate(given)}
    return np.array([values[index[n]] for n in names], dtype=float)
