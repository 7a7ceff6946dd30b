"""qdp_interfaces PrimitiveGoal / PrimitiveStatus <-> the core's PrimitiveGoal and run statistics; PoseStamped <->
the core's PoseTarget (external mode)."""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point, PoseStamped

from qdp_common.ros.convert import WORLD_FRAME, time_from_ns
from qdp_interfaces.msg import PrimitiveGoal as GoalMsg
from qdp_interfaces.msg import PrimitiveStatus
from qdp_primitives.core.primitives import GoalError, PrimitiveGoal
from qdp_primitives.core.reference import PoseTarget


def point_array(p: Point) -> np.ndarray:
    """(3,) float [m] of a geometry_msgs/Point."""
    return np.array([p.x, p.y, p.z], dtype=float)


def point_msg(xyz: np.ndarray) -> Point:
    """geometry_msgs/Point of a (3,) array [m]."""
    x, y, z = (float(c) for c in np.asarray(xyz, dtype=float).reshape(3))
    return Point(x=x, y=y, z=z)


def goal_from_msg(msg: GoalMsg) -> PrimitiveGoal:
    """The core goal of a PrimitiveGoal message; GoalError for a frame other than the world frame.
    (Everything else, finiteness, workspace and parameter sets, is checked by primitives.validate.)"""
    if msg.header.frame_id not in ("", WORLD_FRAME):
        raise GoalError(f"header.frame_id {msg.header.frame_id!r} is not {WORLD_FRAME!r}: goals are in the world frame")
    return PrimitiveGoal(primitive=msg.primitive, pick_m=point_array(msg.pick_world),
                         place_m=point_array(msg.place_world), lift_height_m=float(msg.lift_height_m),
                         duration_s=float(msg.duration_s), mid_speed_mps=float(msg.mid_speed_mps))


def goal_msg(goal: PrimitiveGoal, goal_id: str, stamp_ns: int, image_stamp_ns: int = 0,
             pick_uv: tuple[int, int] = (-1, -1), place_uv: tuple[int, int] = (-1, -1)) -> GoalMsg:
    """A PrimitiveGoal message of a core goal, decided at `stamp_ns` on the image stamped `image_stamp_ns`."""
    msg = GoalMsg(goal_id=goal_id, primitive=goal.primitive, pick_world=point_msg(goal.pick_m),
                  place_world=point_msg(goal.place_m), pick_u=int(pick_uv[0]), pick_v=int(pick_uv[1]),
                  place_u=int(place_uv[0]), place_v=int(place_uv[1]), lift_height_m=float(goal.lift_height_m),
                  duration_s=float(goal.duration_s), mid_speed_mps=float(goal.mid_speed_mps))
    msg.header.stamp = time_from_ns(stamp_ns)
    msg.header.frame_id = WORLD_FRAME
    msg.image_stamp = time_from_ns(image_stamp_ns)
    return msg


def status_msg(goal_id: str, state: int, stamp_ns: int, reason: str = "", progress: float = 0.0,
               coverage: tuple[float, float] = (float("nan"), float("nan")),
               tracking_m: tuple[float, float] = (0.0, 0.0), grasp_success: bool = False) -> PrimitiveStatus:
    """A PrimitiveStatus; coverage = (before, after), tracking_m = (rms, max)."""
    msg = PrimitiveStatus(goal_id=goal_id, state=state, reason=reason, progress=float(progress),
                          coverage_before=float(coverage[0]), coverage_after=float(coverage[1]),
                          tracking_rms_m=float(tracking_m[0]), tracking_max_m=float(tracking_m[1]),
                          grasp_success=bool(grasp_success))
    msg.header.stamp = time_from_ns(stamp_ns)
    msg.header.frame_id = WORLD_FRAME
    return msg


FINAL_STATES = (PrimitiveStatus.REJECTED, PrimitiveStatus.SUCCEEDED, PrimitiveStatus.FAILED)
"""States after which a goal is over."""
STATE_NAMES = {PrimitiveStatus.ACCEPTED: "ACCEPTED", PrimitiveStatus.REJECTED: "REJECTED",
               PrimitiveStatus.RUNNING: "RUNNING", PrimitiveStatus.SUCCEEDED: "SUCCEEDED",
               PrimitiveStatus.FAILED: "FAILED"}


def pose_target_msg(target: PoseTarget, stamp_ns: int, frame_id: str) -> PoseStamped:
    """geometry_msgs/PoseStamped of a pose target, stamped `stamp_ns`, in `frame_id` (the robot's base frame)."""
    msg = PoseStamped()
    msg.header.stamp = time_from_ns(stamp_ns)
    msg.header.frame_id = frame_id
    msg.pose.position = point_msg(target.position_m)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = (float(c) for c in target.quaternion_xyzw)
    return msg


def pose_target_from_msg(msg: PoseStamped, prefix: str) -> PoseTarget:
    """The pose target of a PoseStamped; ValueError if it is not in the base frame of `prefix` or not a pose."""
    o = msg.pose.orientation
    return PoseTarget.from_pose(point_array(msg.pose.position), np.array([o.x, o.y, o.z, o.w]),
                                msg.header.frame_id, prefix)
