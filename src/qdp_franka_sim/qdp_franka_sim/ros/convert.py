"""Messages of the simulated robot <-> numpy: joint states, torque commands, the cloth as a point cloud."""

from __future__ import annotations

import numpy as np
from sensor_msgs.msg import JointState, PointCloud2, PointField

from qdp_common.ros.convert import ns_from_time, time_from_ns
from qdp_franka_sim.core.runner import JOINT_NAMES

WORLD_FRAME = "world"
_CLOUD_FIELDS = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                 for i, n in enumerate(("x", "y", "z", "rgb"))]


class MessageError(ValueError):
    """A message that does not fit the graph's contract; the text says what is wrong."""


def joint_state_msg(stamp_ns: int, q_rad: np.ndarray, dq_rad_s: np.ndarray, effort_nm: np.ndarray) -> JointState:
    """sensor_msgs/JointState of the 7 arm joints: position [rad], velocity [rad/s], effort [N m]."""
    msg = JointState(name=list(JOINT_NAMES), position=np.asarray(q_rad, float).tolist(),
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
    msg = JointState(name=list(JOINT_NAMES), effort=np.asarray(torque_nm, float).tolist())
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
    if list(msg.name) != list(JOINT_NAMES):
        raise MessageError(f"joint names {list(msg.name)} do not match the arm's {list(JOINT_NAMES)}")


def cloth_cloud_msg(stamp_ns: int, vertices_m: np.ndarray, grid_per_edge: int,
                    rgba: tuple[float, float, float, float]) -> PointCloud2:
    """The cloth's vertices as an organised point cloud (height = width = N, point (r, c) = vertex r*N+c),
    coloured with the cloth's colour (the ROS packed-float `rgb` convention)."""
    v = np.asarray(vertices_m, dtype=np.float32)
    n = grid_per_edge
    if v.shape != (n * n, 3):
        raise MessageError(f"cloth vertices have shape {v.shape}, expected ({n * n}, 3)")
    r, g, b = (int(round(255 * c)) for c in rgba[:3])
    packed = np.array([(r << 16) | (g << 8) | b], dtype=np.uint32).view(np.float32)[0]
    points = np.empty((n * n, 4), dtype=np.float32)
    points[:, :3] = v
    points[:, 3] = packed
    msg = PointCloud2(height=n, width=n, fields=_CLOUD_FIELDS, is_bigendian=False, point_step=16,
                      row_step=16 * n, is_dense=True)
    msg.data = points.tobytes()
    msg.header.stamp = time_from_ns(stamp_ns)
    msg.header.frame_id = WORLD_FRAME
    return msg


def cloth_cloud_arrays(msg: PointCloud2) -> tuple[int, np.ndarray, tuple[float, float, float, float]]:
    """(stamp [ns], (N*N, 3) float64 vertices [m], rgba) of a cloth point cloud made by cloth_cloud_msg."""
    if [f.name for f in msg.fields] != ["x", "y", "z", "rgb"] or msg.point_step != 16 or msg.height != msg.width:
        raise MessageError("cloth cloud must be an organised N x N cloud with float32 fields x, y, z, rgb")
    points = np.frombuffer(bytes(msg.data), dtype=np.float32).reshape(-1, 4)
    packed = int(points[0, 3:4].view(np.uint32)[0]) if len(points) else 0
    rgba = (((packed >> 16) & 255) / 255.0, ((packed >> 8) & 255) / 255.0, (packed & 255) / 255.0, 1.0)
    return ns_from_time(msg.header.stamp), points[:, :3].astype(np.float64), rgba
