"""The sim's stand-in of the robot's Cartesian impedance controller (external mode), next to sim_node in arm_container.

On a real Franka, franka_ros2's `cartesian_impedance_example_controller` runs the 1 kHz law in the controller
manager's process and takes its target on `~/equilibrium_pose` (geometry_msgs/PoseStamped). This node plays it with
qdp's own law (qdp_primitives.core.reference.HeldTargetController, CartesianImpedanceController inside): it takes that
node name, so the target topic resolves to the same `/cartesian_impedance_example_controller/equilibrium_pose`;
it answers every `control/joint_state` of the sim with a `control/torque_command` (arm_container passes both in
memory through its lockstep port), following the latest target and holding the last one when the stream stops.
Its effort leaves gravity out and the robot adds its own compensation, as a Franka's does (`robot_torque`). A target
in a frame other than `<prefix>_link0`, or not a pose, is refused (logged) and the last good one held. A new
episode of the sim (`episode`) puts the arm at its ready posture: the stand-in then holds it there.

The robot runs in real time: `node.real_time_factor` bounds its time against wall time (it waits before answering
a state that is ahead), so the sim does not race primitives_node's stream over DDS.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from qdp_common.core.robot import JointNaming
from qdp_common.fields import bounded, check_bounds
from qdp_common.ros import qos
from qdp_common.ros.convert import MessageError
from qdp_common.ros.joints import joint_state_arrays, torque_command_msg
from qdp_common.ros.lockstep import LockstepPort, LockstepPublisher
from qdp_common.ros.params import declare_config, parameters_checked
from qdp_interfaces.msg import EpisodeState
from qdp_primitives.core.impedance import ImpedanceConfig
from qdp_primitives.core.reference import STANDIN_NODE, HeldTargetController
from qdp_primitives.ros.convert import pose_target_from_msg

MAX_WAIT_S = 0.02
"""Longest single wait for wall time to catch up [s]; a robot more than RESYNC_S behind stops trying to catch up."""
RESYNC_S = 0.2


@dataclass(frozen=True)
class StandInConfig:
    """How the stand-in runs (its `node.*` parameters)."""

    control_period_s: float = bounded(0.001, 0.0001, 0.01)
    """Period of the law [s]: the sim's physics step (one torque per joint state)."""
    real_time_factor: float = bounded(1.0, 0.05, 20.0)
    """Largest robot time per wall time [-]: 1 is a real robot."""

    def __post_init__(self) -> None:
        check_bounds(self, "node.")


class StandInController(Node):
    """Thin wrapper of HeldTargetController: the target topic, the lockstep with sim_node, real-time pacing."""

    def __init__(self, **node_kwargs: object) -> None:
        super().__init__(STANDIN_NODE, parameter_overrides=[Parameter("use_sim_time", value=True)], **node_kwargs)
        impedance = declare_config(self, ImpedanceConfig, "impedance.")
        self.naming = declare_config(self, JointNaming, "robot.")
        self.cfg = declare_config(self, StandInConfig, "node.")
        parameters_checked(self)
        self.prefix = self.naming.joint_prefix
        self.core = HeldTargetController(impedance, self.cfg.control_period_s)
        self.torque_pub = self.create_publisher(JointState, "control/torque_command", qos.CONTROL)
        self.state_sub = self.create_subscription(JointState, "control/joint_state", self._on_state, qos.CONTROL)
        self.target_sub = self.create_subscription(PoseStamped, "~/equilibrium_pose", self._on_target, qos.SENSOR)
        self.create_subscription(EpisodeState, "episode", self._on_episode, qos.LATCHED)
        self._anchor: tuple[int, float] | None = None
        self._episode_id = ""

    def lockstep_port(self) -> LockstepPort:
        """The torque end of the lockstep with sim_node, for arm_container to pass in memory."""
        return LockstepPort(self.torque_pub.topic_name, self.state_sub.topic_name, self._on_state,
                            self._lockstep_go_local, lambda: None)

    def _lockstep_go_local(self, publisher: LockstepPublisher) -> None:
        self.destroy_publisher(self.torque_pub)
        self.destroy_subscription(self.state_sub)
        self.torque_pub = publisher

    def _on_target(self, msg: PoseStamped) -> None:
        try:
            self.core.set_target(pose_target_from_msg(msg, self.prefix))
        except ValueError as exc:
            self.get_logger().error(f"target refused, holding the last one: {exc}", throttle_duration_sec=1.0)

    def _on_episode(self, msg: EpisodeState) -> None:
        if msg.episode_id != self._episode_id:
            self._episode_id = msg.episode_id
            self.core.reset()

    def _on_state(self, msg: JointState) -> None:
        try:
            stamp, q, dq = joint_state_arrays(msg, self.prefix)
        except MessageError as exc:
            self.get_logger().error(f"joint state ignored: {exc}", throttle_duration_sec=1.0)
            return
        self._pace(stamp)
        self.torque_pub.publish(torque_command_msg(stamp, self.core.robot_torque(q, dq), self.prefix))

    def _pace(self, stamp_ns: int) -> None:
        """Wait until wall time has caught up with robot time / real_time_factor (the robot is not faster)."""
        now = time.monotonic()
        if self._anchor is None:
            self._anchor = (stamp_ns, now)
        ahead_s = (stamp_ns - self._anchor[0]) / 1e9 / self.cfg.real_time_factor - (now - self._anchor[1])
        if ahead_s > 0:
            time.sleep(min(ahead_s, MAX_WAIT_S))
        elif ahead_s < -RESYNC_S:
            self._anchor = (stamp_ns, now)  # the physics is slower than real time: run as fast as it goes
